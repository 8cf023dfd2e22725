"""What ``slcli report`` runs for a design (slcli.app.report.plan_design): the report's design
runs both columns as they are; a design that lacks some of the faithful column's settings runs
the ones it has; a force planner's static map reads the rows its plan keeps."""

from __future__ import annotations

from slcli.analysis.report_evidence import COLUMNS, NOTES, ROWS
from slcli.app.report import changed_leaves, plan_design
from slcli.control.allocation import NullspaceQpAllocator
from slcli.control.mpc_forces import MpcForceController


def test_the_report_design_runs_the_overlay_as_it_is() -> None:
    plan = plan_design([], None)
    assert plan.columns == COLUMNS and not plan.dropped_settings and not plan.gaps
    assert plan.rows is plan.system.allocator


def test_the_wrench_mpc_runs_every_faithful_setting_it_has() -> None:
    plan = plan_design(["load_controller=mpc"], None)
    assert plan.columns["default"] == ()
    assert sorted(plan.columns["faithful"]) == [
        "++allocation.model_offsets=false",
        '++load_controller.design_model="report"',
        "++quad_controller.trim_integral=false",
    ]
    assert plan.dropped_settings == {
        "load_controller.feedforward=gravity": "unknown key of MpcLoadController"
    }
    assert set(plan.gaps) == {NOTES}  # it has the allocation's rows, not eq. 16's K_pI
    assert "is not eq. 16's law: it has no integral_gain and no feedforward" in plan.gaps[NOTES]


def test_a_force_planner_keeps_no_load_controller_setting_and_reads_its_own_rows() -> None:
    plan = plan_design(["allocation=mpc_forces"], None)
    assert plan.columns["faithful"] == ("++quad_controller.trim_integral=false",)
    assert set(plan.dropped_settings) == {
        "load_controller.feedforward=gravity", "allocation.model_offsets=false",
    }  # fmt: skip
    assert isinstance(plan.system.allocator, MpcForceController)
    assert isinstance(plan.rows, NullspaceQpAllocator)
    assert plan.rows is plan.system.allocator.constraints
    assert set(plan.gaps) == {NOTES} and "plans the forces itself" in plan.gaps[NOTES]
    assert ROWS not in plan.gaps


def test_changed_leaves_names_each_changed_or_new_leaf_by_its_dotted_key() -> None:
    before = {"a": {"b": 1, "c": [1, 2]}, "d": "x"}
    after = {"a": {"b": 1, "c": [1, 3], "e": {"f": True}}, "d": "x", "g": None}
    assert changed_leaves(before, after) == [("a.c", [1, 3]), ("a.e.f", True), ("g", None)]
