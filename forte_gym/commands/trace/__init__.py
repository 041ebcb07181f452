"""Failure tracing behind ``forte-gym trace-failures``: :mod:`.episode` reruns one FORTE episode
beside the privileged oracle and names its failure with the rules of
:mod:`forte_gym.metrics.failures`."""
