"""tether: few-demo trajectory warping and autonomous functional play for robot arms."""

__version__ = "0.1.0"
