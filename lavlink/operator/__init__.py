"""The operator's tools: ``lavlink threat|target|status``, their client library, the
passphrase keys and the MAVProxy module (``module load lavlink.operator.mavproxy``)."""
