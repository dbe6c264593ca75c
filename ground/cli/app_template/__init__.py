"""What ``swarmlink new-app`` writes: an installable package with one onboard app.

`steer` is the app (an antenna controller that steps towards the strongest recent RSSI),
`test_steer` its pytest (the ``swarm`` fixture, against ``gps_align`` on ``acda_pair``),
``pyproject.toml.in`` its project file with the ``swarmlink.onboard`` entry point. The
app is also swarmlink's own example of the API: the tests load it as
``ground.cli.app_template.steer:SteerToStrongest``, so the template that ships is the one
that is tested.
"""
