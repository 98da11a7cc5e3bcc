#!/usr/bin/env bash
# Rebuilds tracks/purdue-gp.yaml from the real Purdue RTK survey (Apache-2.0,
# mlab-upenn/gokart-simulation). Run from the repository root with ../shared/data laid beside it.
# --force: it replaces the tracks/purdue-gp.yaml it made before (byte for byte the same when nothing changed).
# Heights are metres above the WGS84 ellipsoid (docs/files.md); 172.91 m is already one, so it is not converted.
set -euo pipefail
D=${1:-../shared/data/purdue}
av4ev track import \
  --left "$D/boundary_left_rtk.csv" --right "$D/boundary_right_rtk.csv" \
  --origin 40.437687525,-86.944410401,172.91 \
  --reverse --start 1.08306527200207,-2.60382792054552 \
  --name purdue-gp -o tracks/purdue-gp.yaml --force \
  --source "Purdue Grand Prix kart track, West Lafayette IN. RTK survey of both edges, 2021-06-01 (boundary_left_rtk.csv = outer edge, boundary_right_rtk.csv = inner edge), from mlab-upenn/gokart-simulation simulator/models/purdue_racetrack/gps_data/. Built by tracks/make-purdue-gp.sh. Driven counter-clockwise as raced in 2024; origin and start/finish from the 2024 waypoints (mlab-upenn/gokart-autoware.universe gokart/configs/purdue_2024/). Origin altitude 172.91 m above the WGS84 ellipsoid: the origin_altitude of that config, which its EKF uses as an ellipsoidal height; the survey gives ellipsoidal heights of 173.1-174.7 m on the track." \
  --license "Apache-2.0 (survey data of mlab-upenn/gokart-simulation and gokart-autoware.universe)"
