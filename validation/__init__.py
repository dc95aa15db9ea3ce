"""validation: the MuJoCo physics testbed for convnav plans (built on convnav)."""
