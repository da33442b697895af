# AdHocVisit (Silva et al. 2017): ask/give probabilities from visit counts (SPEC.md §3.4).
defaults:
  - no_teaching
  - _self_

name: adhoc_visit
upsilon_ask: 0.5    # student asks w.p. (1 + upsilon_ask)^(-psi(s))
upsilon_give: 1.5   # teacher gives w.p. 1 - (1 + upsilon_give)^(-psi(s))
