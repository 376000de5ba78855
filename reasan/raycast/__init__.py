"""Ray-casting helpers: the synthetic Livox Mid-360 scan pattern and the spherical LiDAR range grid."""
