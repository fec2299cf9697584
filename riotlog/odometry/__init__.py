"""Odometry: the estimator protocol, geometry, the baselines and running an estimator over
a lake's logs (``riotlog infer``). Trained models implement the protocol in
:mod:`riotlog.train`; the app wires them in.
"""
