"""The sweep's typed rows and records: the CSV header, round trips, the stored format.

No Dask and no placement: rows are built by hand, records are the JSON an
earlier drake_collab wrote into its results (copied from a real sweep folder).
"""

from __future__ import annotations

import copy
import csv
import json
import math
from dataclasses import fields, replace
from pathlib import Path

import pytest

from drake_collab.exceptions import DataFormatError, InvalidInputError
from drake_collab.sweep.jobs import GroupLabels, JobLabels
from drake_collab.sweep.records import JobRecord, RobustRecord, finished_row
from drake_collab.sweep.report import COLUMNS, ROBUST_COLUMNS, compare_with_takes
from drake_collab.sweep.rows import (
    RobustRow,
    SummaryRow,
    write_robust_csv,
    write_summary_csv,
)
from drake_collab.sweep.specs import JobTask

# The headers of summary.csv and robust.csv as every sweep so far wrote them.
SUMMARY_HEADER = (
    "name,demo,workspace,robot,cell,role,status,x_m,y_m,yaw_rad,cost_total,cost_accuracy,"
    "cost_orientation,cost_human,cost_joints,cost_workspace,frames_reached,frames,"
    "max_position_error_m,max_orientation_error_rad,min_joint_margin,human_comfort,slowdown,"
    "min_clearance_m,min_human_clearance_m,human_start_x_m,human_start_y_m,wall_time_s,worker,"
    "error,notes"
)
ROBUST_HEADER = (
    "group,cell,robot,role,workspace,takes,members,status,x_m,y_m,yaw_rad,robust_cost_total,"
    "per_take_cost_total,price,all_reached,frames_reached,frames,max_position_error_m,"
    "min_joint_margin,max_distance_m,max_turn_rad,wall_time_s,worker,error,notes"
)

# metadata["sweep"] of a job's result, as drake_collab wrote it before the rows were typed.
OLD_JOB_RECORD = {
    "format": "drake_collab.sweep/1",
    "job": "take0__table_left__iiwa14__recorded",
    "inputs_hash": "d26bc6dccbe4ce1ed6a0ecd7e8e909319e5f317d6b14b1e6fb57024d22845a01",
    "demo": "/tmp/sw_in/take0.npz",
    "workspace": "/tmp/sw_in/table_left.csv",
    "role": "recorded",
    "row": {
        "demo": "/tmp/sw_in/take0.npz",
        "workspace": "/tmp/sw_in/table_left.csv",
        "robot": "iiwa14",
        "cell": "table_left",
        "role": "recorded",
        "name": "take0__table_left__iiwa14__recorded",
        "status": "computed",
        "x_m": 0.35015680779354197,
        "y_m": -0.5087916644633081,
        "yaw_rad": -2.99223280847434,
        "cost_total": 871206.2826044724,
        "cost_accuracy": 10654.877097430784,
        "cost_orientation": 201.50340775178898,
        "cost_human": 116.2238314319252,
        "cost_joints": 1.267987635852725,
        "cost_workspace": 5.472966871155624,
        "frames_reached": 0,
        "frames": 17,
        "max_position_error_m": 0.041375409603731934,
        "max_orientation_error_rad": 0.5407915410731874,
        "human_start_x_m": 0.17878721557219068,
        "human_start_y_m": -0.71739680640384,
        "min_joint_margin": 0.17453292519943298,
        "human_comfort": 11.074841978779752,
        "min_clearance_m": 0.34089996536581324,
        "min_human_clearance_m": 0.21142877228489454,
        "slowdown": "",
        "notes": "the best placement reaches 0/17 frames; retime failed: too fast",
        "wall_time_s": 10.122396807000086,
    },
}
# metadata["sweep"] of each take of a robust group, as it was written.
OLD_ROBUST_RECORD = {
    "format": "drake_collab.sweep/1",
    "kind": "robust",
    "group": "table_left__iiwa14__recorded",
    "inputs_hash": "93a99400255d75d635c89273dac81f68eeaa3f2e48ae4445e1cbb17b64c2d752",
    "takes": ["take0__table_left__iiwa14__recorded", "take1__table_left__iiwa14__recorded"],
    "row": {
        "group": "table_left__iiwa14__recorded",
        "cell": "table_left",
        "robot": "iiwa14",
        "role": "recorded",
        "workspace": "/tmp/sw_in/table_left.csv",
        "takes": 2,
        "members": "take0__table_left__iiwa14__recorded;take1__table_left__iiwa14__recorded",
        "status": "computed",
        "x_m": 0.4090229772752488,
        "y_m": -0.17632830655904022,
        "yaw_rad": -1.8584544089628183,
        "robust_cost_total": 2318.8552161709504,
        "take_costs": [984.4060412961501, 1334.4491748748005],
        "all_reached": True,
        "frames_reached": 34,
        "frames": 34,
        "max_position_error_m": 1.834807448205062e-05,
        "min_joint_margin": 0.17453292519943298,
        "notes": "",
        "wall_time_s": 9.98787254900003,
    },
}

LABELS = JobLabels(demo="takes/t0.npz", workspace="left.csv", robot="iiwa14", cell="left",
                   role="swapped")  # fmt: skip
GROUP = GroupLabels(group="left__iiwa14__swapped", cell="left", robot="iiwa14", role="swapped",
                    workspace="left.csv")  # fmt: skip


def computed_row() -> SummaryRow:
    return SummaryRow.from_record({**OLD_JOB_RECORD["row"], "worker": "host:12"})


def robust_row() -> RobustRow:
    return RobustRow.from_record({**OLD_ROBUST_RECORD["row"], "worker": "host:13"})


def through_csv(rows, write, tmp_path: Path) -> list[dict[str, str]]:
    path = write(rows, tmp_path / "rows.csv")
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_the_headers_are_the_dataclass_fields_in_order():
    assert ",".join(COLUMNS) == SUMMARY_HEADER
    assert ",".join(ROBUST_COLUMNS) == ROBUST_HEADER
    csv_fields = [f.name for f in fields(SummaryRow) if f.metadata.get("csv", True)]
    assert tuple(csv_fields) == COLUMNS == SummaryRow.columns()
    assert [f.name for f in fields(SummaryRow)] == [*COLUMNS, "traceback"]
    assert [f.name for f in fields(RobustRow)] == [*ROBUST_COLUMNS, "take_costs", "traceback"]


def test_a_written_csv_has_the_header_and_reads_back_to_the_same_rows(tmp_path):
    failed = replace(
        SummaryRow.of("broken", LABELS, "failed", error="DataFormatError: bad file"),
        worker="host:1",
        wall_time_s=0.25,
        traceback="Traceback (most recent call last): ...",
    )
    rows = [computed_row(), failed, SummaryRow.of("later", LABELS)]
    path = write_summary_csv(rows, tmp_path / "summary.csv")
    assert path.read_text(encoding="utf-8").splitlines()[0] == SUMMARY_HEADER
    back = [SummaryRow.from_csv_row(r) for r in through_csv(rows, write_summary_csv, tmp_path)]
    # Exact, but for what the CSV does not hold: the traceback.
    assert back == [rows[0], replace(failed, traceback=None), rows[2]]
    assert [r.to_csv_row() for r in back] == [r.to_csv_row() for r in rows]


def test_robust_rows_read_back_from_robust_csv_also_with_nan(tmp_path):
    taken = computed_row()
    own = replace(taken, x_m=0.40, y_m=-0.20, yaw_rad=-1.80, cost_total=1000.0)
    done = compare_with_takes(robust_row(), [own, replace(own, status="failed", cost_total=None)])
    assert isinstance(done, RobustRow) and math.isnan(done.per_take_cost_total)
    failed = RobustRow.of(GROUP, ["a", "b"], "failed", error="ValueError (take a): boom")
    rows = [done, failed]
    cells = through_csv(rows, write_robust_csv, tmp_path)
    assert list(cells[0]) == list(ROBUST_COLUMNS)
    assert cells[0]["all_reached"] == "true" and cells[0]["price"] == "nan"
    back = [RobustRow.from_csv_row(r) for r in cells]
    assert back[1] == failed and back[1].member_names == ["a", "b"]
    assert math.isnan(back[0].price)
    # Exact as CSV text; the fields that are not columns (take_costs) are not in it.
    assert back[0].to_csv_row() == done.to_csv_row()
    assert back[0].take_costs is None and done.take_costs is not None


def test_bad_csv_lines_are_refused():
    cells = computed_row().to_csv_row()
    with pytest.raises(DataFormatError, match="missing columns"):
        SummaryRow.from_csv_row({k: v for k, v in cells.items() if k != "notes"})
    with pytest.raises(DataFormatError, match="unknown columns"):
        SummaryRow.from_csv_row({**cells, "colour": "red"})
    with pytest.raises(DataFormatError, match="column 'frames'"):
        SummaryRow.from_csv_row({**cells, "frames": "many"})
    with pytest.raises(DataFormatError, match="column 'status'"):
        SummaryRow.from_csv_row({**cells, "status": "done"})
    with pytest.raises(DataFormatError, match="column 'role'"):
        SummaryRow.from_csv_row({**cells, "role": "robot"})


def test_an_old_record_reads_into_a_row_and_is_written_back_the_same():
    record = JobRecord.from_json(OLD_JOB_RECORD)
    row = record.row
    assert row.status == "computed" and row.frames == 17 and row.slowdown is None
    assert row.worker is None and row.error is None and row.traceback is None
    # The same keys and values: an old folder resumes, an old reader reads a new one.
    assert record.to_json() == OLD_JOB_RECORD
    assert json.loads(json.dumps(record.to_json())) == OLD_JOB_RECORD
    group = RobustRecord.from_json(OLD_ROBUST_RECORD)
    assert group.row.take_costs == (984.4060412961501, 1334.4491748748005)
    assert group.row.notes is None and group.row.min_joint_margin == pytest.approx(0.1745, 1e-3)
    assert group.to_json() == OLD_ROBUST_RECORD


def test_the_record_round_trip_is_exact_but_for_the_worker():
    for row in (computed_row(), robust_row()):
        assert row.worker is not None
        back = type(row).from_record(json.loads(json.dumps(row.to_record())))
        assert back == replace(row, worker=None)
    failed = replace(
        SummaryRow.of("x", LABELS, "failed", error="boom"), traceback="tb", wall_time_s=1.0
    )
    assert SummaryRow.from_record(failed.to_record()) == failed


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"colour": "red"}, r"unknown keys \['colour'\]"),
        ({"frames": 17.0}, "'frames': expected an integer"),
        ({"x_m": "0.3"}, "'x_m': expected a number"),
        ({"status": "done"}, "'status'"),
        ({"name": None}, "'name': expected text"),
    ],
)
def test_bad_records_are_refused(change, message):
    with pytest.raises(DataFormatError, match=message):
        SummaryRow.from_record({**OLD_JOB_RECORD["row"], **change})


def test_a_damaged_stored_record_means_compute_again(tmp_path, monkeypatch):
    import drake_collab.sweep.records as records

    task = JobTask(
        name="take0", demo="d.npz", workspace="w.csv", workspace_sha="0" * 64, human_body=None,
        robot_body=None, max_gap=0.1, role="recorded", scenario_yaml="", result_path="r.npz",
        inputs_hash=OLD_JOB_RECORD["inputs_hash"], labels=LABELS,
    )  # fmt: skip
    stored = copy.deepcopy(OLD_JOB_RECORD)
    monkeypatch.setattr(records, "stored_record", lambda path: stored)
    assert finished_row(task) == SummaryRow.from_record(OLD_JOB_RECORD["row"])
    stored["row"]["frames"] = "seventeen"
    assert finished_row(task) is None
    stored["row"]["frames"] = 17
    stored["role"] = "robot"
    assert finished_row(task) is None
    stored["role"] = "recorded"
    stored["inputs_hash"] = "another"
    assert finished_row(task) is None


def test_a_row_reads_as_a_mapping_of_the_fields_that_are_set():
    row = SummaryRow.of("later", LABELS)
    assert row["name"] == "later" and row["role"] == "swapped" and row.get("cost_total") is None
    with pytest.raises(KeyError):
        row["cost_total"]
    assert "error" not in row and "status" in row
    assert dict(row) == {
        "name": "later", "demo": "takes/t0.npz", "workspace": "left.csv", "robot": "iiwa14",
        "cell": "left", "role": "swapped", "status": "not run",
    }  # fmt: skip
    assert computed_row()["cost_total"] == pytest.approx(871206.28)


def test_rows_are_immutable_and_their_literals_are_checked():
    from dataclasses import FrozenInstanceError

    from drake_collab.sweep.jobs import as_role

    row = SummaryRow.of("a", LABELS)
    with pytest.raises(FrozenInstanceError):
        row.status = "failed"  # type: ignore[misc]
    assert as_role("swapped") == "swapped"
    with pytest.raises(InvalidInputError, match="role must be one of"):
        as_role("human")
