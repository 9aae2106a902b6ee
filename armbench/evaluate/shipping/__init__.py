"""Whether an agent ships: the success criteria, the shipping bars and the model cards.

Imports every room below it (:mod:`~armbench.evaluate.spec`, :mod:`~armbench.evaluate.linear`,
:mod:`~armbench.evaluate.run`, :mod:`~armbench.evaluate.reporting`).

- :mod:`~armbench.evaluate.shipping.cards`: success criteria and the shipped agents' cards;
- :mod:`~armbench.evaluate.shipping.verdicts`: the v2 agents' shipping bars;
- :mod:`~armbench.evaluate.shipping.residual_verdicts`,
  :mod:`~armbench.evaluate.shipping.residual_cards`: residual agents against their bases.
"""
