"""torsioride: semi-active torsion-damper suspension benchmark (ride model, terrain, ISO 2631-1, Gymnasium env).

Importing the package registers the Gymnasium environments (the environment module itself is
imported lazily, by ``gym.make``), one id per benchmark task (unloaded vehicle, 5 km/h, the
sensing track ``obs_mode="sensors"``), versioned as Gymnasium's own ids are:

============================  ======================  ==================================
id                            suspended axle(s)        kwargs
============================  ======================  ==================================
``TorsioRide-Both-v0``        front and rear           axle="both"
``TorsioRide-Front-v0``       front                    axle="front"
``TorsioRide-Rear-v0``        rear                     axle="rear"
``TorsioRide-v0``             both (the general id)    axle="both"; every argument free
============================  ======================  ==================================

Every id takes the environment's keyword arguments on top (``gym.make("TorsioRide-Front-v0",
obs_mode="state")``); ``TorsioRide-v0`` is kept for code that assembles a task from kwargs.
No ``max_episode_steps``: the environment truncates itself at ``episode_s`` (30 s = 3000 steps).
A new version of an id (``-v1``) will mark any change of a task's definition."""

__version__ = "0.2.0"

#: the benchmark tasks: id -> the keyword arguments registered with it
TASKS = {
    "TorsioRide-Both-v0": {"axle": "both", "load": "unloaded", "speed_kmh": 5.0, "obs_mode": "sensors"},
    "TorsioRide-Front-v0": {"axle": "front", "load": "unloaded", "speed_kmh": 5.0, "obs_mode": "sensors"},
    "TorsioRide-Rear-v0": {"axle": "rear", "load": "unloaded", "speed_kmh": 5.0, "obs_mode": "sensors"},
}


def _register() -> None:
    try:
        import gymnasium
    except ImportError:  # physics layer usable without gymnasium
        return
    ids = {"TorsioRide-v0": {"axle": "both", "load": "unloaded", "speed_kmh": 5.0}, **TASKS}
    for env_id, kwargs in ids.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="torsioride_env.envs:TorsioRideEnv",
            vector_entry_point="torsioride_env.envs:TorsioRideVectorEnv",
            kwargs=dict(kwargs),
        )


_register()
