import json
import re
from pathlib import Path

import numpy as np
import pytest

from nets.slam.world import InvalidEnvironment, load_environment
from nets.slam.world.geometry import point_segment_distance


def _env(**over):
    data = {
        "format": "neuromesh-env",
        "version": 1,
        "name": "t",
        "places": [[0.0, 0.0]],
        "obstacles": [
            {"name": "wall", "points": [[1.0, -1.0], [1.0, 1.0]]},
            {"name": "box", "points": [[-1.0, -1.0], [-0.5, -1.0], [-0.5, -0.5]], "closed": True},
        ],
    }
    data.update(over)
    return data


def _obstacle(**fields):
    return {"name": "bad", **fields}


def _load(tmp_path, data, name="env.json"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return load_environment(path)


def _fails(tmp_path, data, *fragments):
    with pytest.raises(InvalidEnvironment) as e:
        _load(tmp_path, data)
    msg = str(e.value)
    assert msg.startswith(str(tmp_path / "env.json") + ": ")
    for f in fragments:
        assert f in msg, f"{f!r} not in {msg!r}"


def test_valid_file_loads_with_default_bounds(tmp_path):
    env = _load(tmp_path, _env(places=[[0.25, -0.5]]))
    assert env.bounds == (-1.75, -2.5, 2.25, 1.5)  # 4 m x 4 m centred on place 0
    assert len(env.segments()) == 1 + 3  # open wall: 1 edge; closed triangle: 3
    assert env.source == str(tmp_path / "env.json")


@pytest.mark.parametrize(
    "data, fragments",
    [
        ('{"format": "neuromesh-env", "version": 1,', ["not valid JSON", "line 1"]),
        ("[1, 2]", ["top level must be a JSON object"]),
        (_env(version=2), ["version 2", "knows version 1"]),
        (_env(format="something"), ["format is 'something'"]),
        (_env(obstacle=[]), ["unknown key 'obstacle'"]),
        ({k: v for k, v in _env().items() if k != "places"}, ["missing key 'places'"]),
        (_env(obstacles=[_obstacle(pts=[[0, 1], [1, 1]], points=[[1, 2], [2, 2]])]), ["obstacle 0 ('bad')", "'pts'"]),
        (_env(obstacles=[_obstacle(points=[[1, 1], [2, "x"]])]), ["obstacle 0 ('bad')", "point 1", "'x'"]),
        (_env(obstacles=[_obstacle(points=[[1, 1], [2, 2, 3]])]), ["obstacle 0 ('bad')", "point 1", "[2, 2, 3]"]),
        (_env(obstacles=[_obstacle(points=[[1, 1], [2, 2]], closed="yes")]), ["obstacle 0 ('bad')", "'yes'"]),
        (_env(bounds=[0, 0, 1]), ["bounds", "[0, 0, 1]"]),
        (_env(bounds=[1, -2, -1, 2]), ["bounds", "min < max", "[1.0, -2.0, -1.0, 2.0]"]),
        (_env(places=[]), ["at least one place"]),
    ],
)
def test_schema_errors_name_the_problem(tmp_path, data, fragments):
    _fails(tmp_path, data, *fragments)


def test_non_finite_coordinate_names_obstacle_point_axis_and_value(tmp_path):
    text = json.dumps(_env()).replace("[-0.5, -0.5]", "[-0.5, NaN]")
    _fails(tmp_path, text, "obstacle 1 ('box')", "point 2", "non-finite y = nan")
    text = json.dumps(_env()).replace("[1.0, 1.0]", "[Infinity, 1.0]")
    _fails(tmp_path, text, "obstacle 0 ('wall')", "point 1", "non-finite x = inf")


def test_too_few_points(tmp_path):
    _fails(tmp_path, _env(obstacles=[_obstacle(points=[[1, 1]])]), "obstacle 0 ('bad')", "at least 2 points, got 1")
    closed = _obstacle(points=[[1, 1], [2, 1]], closed=True)
    _fails(tmp_path, _env(obstacles=[closed]), "obstacle 0 ('bad')", "closed", "at least 3 points, got 2")


def test_zero_length_edges(tmp_path):
    ob = _obstacle(points=[[1, 1], [2, 1], [2, 1], [2, 2]])
    _fails(tmp_path, _env(obstacles=[ob]), "obstacle 0 ('bad')", "points 1 and 2 coincide at [2.0, 1.0]")
    ob = _obstacle(points=[[1, 1], [2, 1], [2, 2], [1, 1]], closed=True)
    _fails(tmp_path, _env(obstacles=[ob]), "points 3 and 0 coincide at [1.0, 1.0]", "do not repeat the first point")


def test_a_closed_obstacle_that_meets_itself_is_refused(tmp_path):
    bowtie = _obstacle(points=[[1, 1], [2, 2], [2, 1], [1, 2]], closed=True)
    _fails(tmp_path, _env(obstacles=[bowtie]), "obstacle 0 ('bad')", "edges 0 and 2 cross", "simple polygon")
    pinched = _obstacle(points=[[1, 1], [3, 1], [3, 3], [2, 1], [1, 3]], closed=True)  # point 3 on edge 0
    _fails(tmp_path, _env(obstacles=[pinched]), "point 3 lies on edge 0")
    open_x = _obstacle(points=[[1, 1], [2, 2], [2, 1], [1, 2]])  # an open polyline may cross itself: two walls
    assert len(_load(tmp_path, _env(obstacles=[open_x])).segments()) == 3
    c = [[1, 1], [3, 1], [3, 1.5], [1.5, 1.5], [1.5, 2.5], [3, 2.5], [3, 3], [1, 3]]
    c_shape = _obstacle(points=c, closed=True)
    assert len(_load(tmp_path, _env(obstacles=[c_shape])).segments()) == 8  # concave, simple


def test_unnamed_obstacles_are_named_by_index(tmp_path):
    obs = [{"points": [[1, 1], [2, 1]]}, {"points": [[3, 3], [3, 3]]}]
    _fails(tmp_path, _env(obstacles=obs), "obstacle 1: points 0 and 1 coincide")


def test_place_checks(tmp_path):
    _fails(tmp_path, _env(places=[[0, 0], [3.0, 0.5]]), "place 1 (3, 0.5)", "outside the bounds [-2.0, -2.0, 2.0, 2.0]")
    _fails(tmp_path, _env(places=[[-0.6, -0.9]]), "place 0 (-0.6, -0.9)", "inside the closed obstacle 1 ('box')")
    _fails(tmp_path, _env(places=[[0.97, 0.0]]), "place 0 (0.97, 0)", "0.030 m from obstacle 0 ('wall')", "0.05 m")
    _load(tmp_path, _env(places=[[0.94, 0.0]]))  # 6 cm is clear enough


def test_the_documented_example_loads(tmp_path):
    doc = (Path(__file__).parents[1] / "docs" / "environments.md").read_text()
    example = re.search(r"```json\n(.*?)```", doc, re.S).group(1)
    env = _load(tmp_path, example)
    assert env.name == "my room" and [ob.closed for ob in env.obstacles] == [False, True]


def test_unknown_builtin_name_lists_the_choices():
    with pytest.raises(InvalidEnvironment, match=r"unknown environment 'five'.*1, 2, 3, 4, maze"):
        load_environment("five")


def test_a_missing_file_or_a_directory_is_named_as_such(tmp_path):
    with pytest.raises(InvalidEnvironment, match=r"environment file '.*room.json' does not exist \(built-in: 1, 2"):
        load_environment(tmp_path / "room.json")
    with pytest.raises(InvalidEnvironment, match=r"environment file '.*' is a directory"):
        load_environment(tmp_path)


# -- the five built-in environments, against the dimensions docs/environments.md states --------------


def _side_lengths(points):
    return np.hypot(*np.diff(points, axis=0).T)


@pytest.mark.parametrize("name, side", [("1", 1.5), ("2", 2.1)])
def test_square_rooms(name, side):
    env = load_environment(name)
    (walls,) = env.obstacles
    np.testing.assert_allclose(_side_lengths(walls.points), side, atol=1e-9)
    centre = walls.points[:4].mean(axis=0)
    assert 0.05 < np.hypot(*centre) < 0.15  # near, not at, the centre
    assert env.bounds == (-2.0, -2.0, 2.0, 2.0)
    assert env.visible_occupancy(0).sum() == env.occupancy().sum()  # a convex room is seen whole


def test_env3_box_and_l_block():
    env = load_environment("3")
    box, ell = env.obstacles
    segs = box.edges()
    assert point_segment_distance([0.0, 0.0], segs).min() == pytest.approx(1.2, abs=0.01)
    assert np.degrees(np.arctan2(*box.points.mean(axis=0)[::-1])) == pytest.approx(135, abs=5)  # north-west
    assert max(_side_lengths(np.vstack([box.points, box.points[:1]]))) == pytest.approx(1.2, abs=0.01)
    corner = ell.points[np.argmin(np.hypot(*ell.points.T))]
    assert 1.0 <= np.hypot(*corner) <= 1.5 and corner[0] > 0 and corner[1] < 0  # south-east, facing the robot


def test_env4_cube_and_u_block():
    env = load_environment("4")
    cube, u = env.obstacles
    np.testing.assert_allclose(_side_lengths(np.vstack([cube.points, cube.points[:1]])), 0.6, atol=1e-9)
    assert 1.2 <= point_segment_distance([0.0, 0.0], cube.edges()).min() <= 1.4 and cube.points[:, 1].min() > 0
    assert np.ptp(u.points[:, 0]) == pytest.approx(1.3, abs=1e-9) and u.points[:, 1].max() < 0
    # opening towards the robot: a ray straight south passes between the arms to the base
    assert env.polar_profile(0, -np.pi / 2) == pytest.approx(1.55, abs=1e-9)


def test_maze_places_and_corridors():
    env = load_environment("maze")
    assert len(env.places) == 15
    assert env.bounds == (-4.0, -4.0, 4.0, 4.0)
    assert np.all(env.occupancy(20).any(axis=1)[1:-1])  # the maze spans the window vertically
    # corridors are 1 m wide: from each place the nearest wall is 0.5 m away
    for i in range(len(env.places)):
        d = point_segment_distance(env.places[i], env.segments()).min()
        assert d == pytest.approx(0.5, abs=1e-9)
    gaps = np.hypot(*np.diff(env.places, axis=0).T)
    assert np.sum(np.isclose(gaps, 1.0)) >= 12  # 1 m apart along the corridors
