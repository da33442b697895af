"""The macro-observation model: classifier output streams and the filters that turn them into a posterior over an
object's class — majority vote, SSBF, Dirichlet filters and HBNI (docs/SPEC.md §3.9). The quadrotor's frame-based
detectors (``envs.quadrotor.detector``) and ``algo=hbni_filtering`` use it."""
