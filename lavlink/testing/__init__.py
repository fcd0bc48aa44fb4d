"""Support for engineers' tests: the pytest plugin with the SITL vehicle fixtures (:mod:`lavlink.testing.plugin`)."""
