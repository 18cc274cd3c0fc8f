"""The sweep plan (valvelut.pipeline.plan): what the Snakefile, the studies and the benchmarks share."""
from valvelut import config
from valvelut.pipeline import plan


def _cfg(kind, strokes=(0.1e-3, 0.12e-3, 0.3e-3), dps=(6e5, 9e5), ratio=1.3):
    return config.load(overrides={"sweep.strokes": list(strokes), "sweep.pressure_drops": list(dps),
                                  "solver.initial_fields": kind, "solver.neighbour_stroke_ratio": ratio})


def test_starts_follow_initial_fields():
    inits = {k: {(c.ix, c.jp): c.init for c in plan.plan(_cfg(k)).cases if c.init} for k in ("rest", "previous_dp", "neighbours")}
    assert inits["rest"] == {}
    assert inits["previous_dp"] == {(0, 1): (0, 0), (1, 1): (1, 0), (2, 1): (2, 0)}
    assert inits["neighbours"] == {(0, 1): (0, 0), (1, 1): (1, 0), (2, 1): (2, 0), (1, 0): (0, 0)}


def test_chains_cover_every_case_once_each_after_its_start():
    for kind in ("rest", "previous_dp", "neighbours"):
        p = plan.plan(_cfg(kind))
        seen = [(c.ix, c.jp) for chain in p.chains() for c in chain]
        assert sorted(seen) == sorted((c.ix, c.jp) for c in p.cases)
        for chain in p.chains():
            done = set()
            for c in chain:
                assert c.init is None or c.init in done
                done.add((c.ix, c.jp))
    assert len(plan.plan(_cfg("neighbours")).chains()) == 2  # x1 continues x0's chain


def test_priorities_level_by_level_largest_stroke_first_cheap_jobs_above():
    p = plan.plan(_cfg("previous_dp", strokes=(0.1e-3, 0.3e-3, 0.5e-3)))
    order = sorted(p.cases, key=lambda c: -c.priority)
    assert [(c.ix, c.jp) for c in order] == [(2, 0), (1, 0), (0, 0), (2, 1), (1, 1), (0, 1)]
    assert p.mesh_priority > p.post_priority > max(c.priority for c in p.cases)


def test_folders_and_inputs():
    cfg = _cfg("previous_dp")
    p = plan.plan(cfg)
    assert p.cfd == f"results/{cfg['valve']['name']}/cfd-{config.cfd_hash(cfg)}"
    assert p.case_dir(2, 1) == f"{p.cfd}/x02/dp01"
    assert p.solve_inputs("02", "01") == {"mesh": f"{p.cfd}/x02/mesh/mesh.json", "init": f"{p.cfd}/x02/dp00/solve.json"}
    assert plan.init_option(p.solve_inputs(2, 1)["init"]) == f"--init-from {p.cfd}/x02/dp00"
    assert plan.init_option(None) == ""
    assert len(p.point_files()) == 6 and p.first_points() == [(x, 6e5) for x in p.strokes]
    assert set(p.study_files) == {k for k in config.UNCERTAINTY_FILES if cfg["uncertainty"][k]}
