"""The robots' data sheet: parameters (robots.toml), the pinocchio model, URDF."""
