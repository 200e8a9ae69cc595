"""replay: online physics replay of a gait in MuJoCo (the online layer above `gaitsim`).

It will track a `gaitsim` trajectory under computed torque with impulsive velocity resets,
check every contact condition on the measured run, and log it to Rerun and video. It imports
`gaitsim`; `gaitsim` never imports it. The package is installed from the foundation on so that
the layering is fixed before the physics replay issue fills it.
"""

__all__: list[str] = []
