"""torsioride: semi-active torsion-damper suspension benchmark (ride model, terrain, ISO 2631-1, Gymnasium env).

Importing the package registers the Gymnasium environment ``TorsioRide-v0`` (the environment
module itself is imported lazily, by ``gym.make``)."""

__version__ = "0.1.0"


def _register() -> None:
    try:
        import gymnasium
    except ImportError:  # physics layer usable without gymnasium
        return
    if "TorsioRide-v0" in gymnasium.registry:
        return
    gymnasium.register(
        id="TorsioRide-v0",
        entry_point="torsioride_env.envs:TorsioRideEnv",
        vector_entry_point="torsioride_env.envs:TorsioRideVectorEnv",
        # no max_episode_steps: the environment truncates itself at episode_s (30 s = 3000 steps)
        kwargs={"axle": "both", "load": "unloaded", "speed_kmh": 5.0},
    )


_register()
