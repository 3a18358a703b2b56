"""The evaluation harness: sessions flown in process against the SITL and scored by its truth.

This is the only part of groundtune that may import ``sitl_bridge``; the live path
(``session``, ``link``, ``protocol``, ``core``) never does.

Modules in data-flow order:

- ``sim_setup``         the scenario's SITL set-up and gains by name (checked by sitl_bridge)
- ``variants``          strategy variants: the scenario with keys overridden (a Variant)
- ``targets``           the one call of the truth; the gains where it meets the targets
- ``run_record``        RunRecord: what one session produced, and its JSON lines
- ``simdrive``          one session driven in process against the SITL (no sockets)
- ``montecarlo``        campaigns of in-process sessions scored by the truth oracle
- ``campaign_summary``  a campaign's metrics from its run records alone, and their tables
- ``information_bound`` the Cramer-Rao flight time a strategy is compared with
- ``diagnosis``         where campaign sessions go wrong; counterfactual Gauss-Newton steps
"""
