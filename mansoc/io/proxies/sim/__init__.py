"""The physics-backed hand: a MuJoCo scene generated from the hand model and the object
(:mod:`~mansoc.io.proxies.sim.mjcf`), stepped with the hand's controllers and sensing
(:mod:`~mansoc.io.proxies.sim.world`)."""
