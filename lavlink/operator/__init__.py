"""The operator's tools (issue 12): ``lavlink threat|target|status``, their client library, the
passphrase keys and the MAVProxy module (``module load lavlink.mavproxy``)."""
