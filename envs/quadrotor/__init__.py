"""The MuJoCo quadrotor team domain (docs/SPEC.md §2.7): vehicle and scene MJCF (``model``), cascaded controller
(``control``), many worlds in one scene (``physics``), the target detector (``detector``) and the macro-action
Dec-POSMDP in DecTL's batched layout (``env``)."""

from envs.quadrotor.env import QuadrotorConfig, QuadrotorEnv

__all__ = ["QuadrotorConfig", "QuadrotorEnv"]
