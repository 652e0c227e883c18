"""The path-adaptive part of PAHF (paper 2.2.2): IV datasets, the network, shipped models.

Run-time use needs numpy only (:func:`predict_iv`, :func:`choose_iv`); dataset generation on a
cluster needs the ``cluster`` extra and training the ``learn`` extra.
"""

from contiplan.learning.predict import IVChoice, choose_iv, model_for, planner_iv, predict_iv

__all__ = ["IVChoice", "choose_iv", "model_for", "planner_iv", "predict_iv"]
