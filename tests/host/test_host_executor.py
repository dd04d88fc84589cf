"""Execution: only what output nodes need, upstream first, each node once; results, ui, errors and the cache."""

import pytest

from tests.host.host_toy import api, call_log
from tex4d_host import NodeExecutionError, run_workflow


def run(prompt, toy, cache, tmp_path, **kwargs):
    return run_workflow(prompt, pack=toy, output_dir=tmp_path / "out", cache=cache, **kwargs)


DIAMOND = api(
    ("1", "ToyNumber", {"value": 2.0}),
    ("2", "ToyDouble", {"x": ["1", 0]}),
    ("3", "ToySeeded", {"seed": 3, "mode": "add", "base": ["1", 0]}),
    ("4", "ToyText", {"value": ["2", 0], "label": "a"}),
    ("5", "ToySaveText", {"text": ["4", 0], "filename_prefix": "d"}),
    ("6", "ToyNumberSink", {"number": ["3", 0]}),
    ("7", "ToyDouble", {"x": ["3", 0]}),  # no output node needs it
)


def test_runs_needed_nodes_once_in_dependency_order(toy, cache, tmp_path):
    result = run(DIAMOND, toy, cache, tmp_path)
    names = call_log().names()
    assert names.count("ToyNumber") == 1 and names.count("ToyDouble") == 1  # #7 never runs
    order = result.executed
    assert set(order) == {"1", "2", "3", "4", "5", "6"}
    for upstream, downstream in [("1", "2"), ("1", "3"), ("2", "4"), ("4", "5"), ("3", "6")]:
        assert order.index(upstream) < order.index(downstream)
    assert result.outputs["3"] == (5.0,) and result.outputs["6"] == (5.0,) and result.outputs["5"] == ()
    assert result.ui["6"] == {"numbers": [5.0]}  # {"ui": ..., "result": ...} return
    assert result.ui["5"]["texts"][0]["filename"] == "d_00001_.txt"
    assert "1" not in result.ui  # plain tuple return: no ui


def test_hidden_inputs(toy, cache, tmp_path):
    prompt = api(("1", "ToyNumber", {"value": 1.0}), ("9", "ToyShow", {"anything": ["1", 0]}))
    result = run(prompt, toy, cache, tmp_path)
    assert result.ui["9"] == {"values": [1.0], "node": ["9"], "prompt_size": [2]}
    assert call_log().CALLS[-1] == ("ToyShow", {"anything": 1.0, "node_id": "9", "has_workflow": False})


def test_optional_inputs_left_out_are_not_passed(toy, cache, tmp_path):
    prompt = api(
        ("1", "ToyNumber", {"value": 1.0}),
        ("2", "ToySeeded", {"seed": 2, "mode": "add", "base": ["1", 0]}),
        ("3", "ToyNumberSink", {"number": ["2", 0]}),
    )
    run(prompt, toy, cache, tmp_path)
    assert ("ToySeeded", {"seed": 2, "mode": "add", "base": 1.0, "offset": 0, "variant": "x"}) in call_log().CALLS


def test_rerun_reuses_unchanged_nodes(toy, cache, tmp_path):
    first = run(DIAMOND, toy, cache, tmp_path)
    assert first.cached == ()
    call_log().CALLS.clear()
    again = run(DIAMOND, toy, cache, tmp_path)
    assert again.executed == () and set(again.cached) == set(first.executed) and call_log().CALLS == []
    assert again.outputs == first.outputs and again.files_written == ()
    # change one constant: that node and everything downstream of it run again, nothing else
    changed = {**DIAMOND, "3": {"class_type": "ToySeeded", "inputs": {"seed": 4, "mode": "add", "base": ["1", 0]}}}
    third = run(changed, toy, cache, tmp_path)
    assert set(third.executed) == {"3", "6"} and set(third.cached) == {"1", "2", "4", "5"}
    assert third.outputs["6"] == (6.0,)


def test_upstream_change_reaches_downstream(toy, cache, tmp_path):
    run(DIAMOND, toy, cache, tmp_path)
    changed = {**DIAMOND, "1": {"class_type": "ToyNumber", "inputs": {"value": 5.0}}}
    result = run(changed, toy, cache, tmp_path)
    assert set(result.executed) == {"1", "2", "3", "4", "5", "6"}
    assert (tmp_path / "out" / "d_00002_.txt").read_text() == "a=10.0"


def test_is_changed_forces_a_rerun(toy, cache, tmp_path):
    prompt = api(("1", "ToyChecked", {"value": 4}), ("2", "ToyNumberSink", {"number": ["1", 0]}))
    run(prompt, toy, cache, tmp_path)
    assert run(prompt, toy, cache, tmp_path).executed == ()
    call_log().STATE["version"] = 2
    assert run(prompt, toy, cache, tmp_path).executed == ("1", "2")
    assert call_log().names() == ["ToyChecked", "ToyNumberSink", "ToyChecked", "ToyNumberSink"]


def test_the_process_cache_is_the_default(toy, tmp_path):
    from tex4d_host import PROCESS_CACHE

    prompt = api(("1", "ToyNumber", {"value": 77.0}), ("2", "ToyNumberSink", {"number": ["1", 0]}))
    run_workflow(prompt, pack=toy, output_dir=tmp_path)
    assert run_workflow(prompt, pack=toy, output_dir=tmp_path).cached == ("1", "2")
    PROCESS_CACHE.clear()


TWO_TENSORS = api(
    ("1", "ToyTensor", {"size": 10}),
    ("2", "ToyTensorSink", {"tensor": ["1", 0]}),
    ("3", "ToyTensor", {"size": 20}),
    ("4", "ToyTensorSink", {"tensor": ["3", 0]}),
)


def test_without_keeping_outputs_each_is_let_go_after_its_last_reader(toy, cache, tmp_path):
    """The command line's mode: node 1's tensor is gone by the time node 4 runs, and nothing is cached."""
    result = run(TWO_TENSORS, toy, cache, tmp_path, keep_outputs=False)
    assert result.executed == ("1", "2", "3", "4")
    assert result.ui["2"] == {"alive": [1]} and result.ui["4"] == {"alive": [1]}
    assert result.outputs == {} and run(TWO_TENSORS, toy, cache, tmp_path).cached == ()


def test_an_output_nobody_reads_is_let_go_while_its_nodes_other_outputs_are_read(toy, cache, tmp_path):
    prompt = api(
        ("1", "ToyTensorPair", {}),
        ("2", "ToyTensorSink", {"tensor": ["1", 0]}),
        ("3", "ToyTensorSink", {"tensor": ["1", 0]}),
    )
    assert run(prompt, toy, cache, tmp_path, keep_outputs=False).ui["3"] == {"alive": [1]}
    assert run(prompt, toy, cache, tmp_path).ui["3"] == {"alive": [2]}


def test_keeping_outputs_holds_every_output_for_the_cache(toy, cache, tmp_path):
    result = run(TWO_TENSORS, toy, cache, tmp_path)
    assert result.ui["4"] == {"alive": [2]} and result.outputs["3"][0].shape == (20,)


def test_other_folders_start_without_cached_results(toy, cache, tmp_path):
    prompt = api(
        ("1", "ToyNumber", {"value": 1.0}),
        ("2", "ToyText", {"value": ["1", 0], "label": "x"}),
        ("3", "ToySaveText", {"text": ["2", 0], "filename_prefix": "f"}),
    )
    first = run_workflow(prompt, pack=toy, output_dir=tmp_path / "a", cache=cache)
    assert run_workflow(prompt, pack=toy, output_dir=tmp_path / "a", cache=cache).cached == ("1", "2", "3")
    elsewhere = run_workflow(prompt, pack=toy, output_dir=tmp_path / "b", cache=cache)
    assert elsewhere.executed == first.executed and (tmp_path / "b" / "f_00001_.txt").is_file()


@pytest.mark.parametrize(
    "failure, message",
    [
        (
            "input_error",
            "Node #9 (ToyFailing) failed: Toy Failing: input 'failure': is 'input_error'. Pick another value.",
        ),
        ("runtime_error", "Node #9 (ToyFailing) failed: RuntimeError: the toy broke"),
        (
            "bad_return",
            "Node #9 (ToyFailing) failed: NodeReturnError: the node returned 2 value(s) but declares 1 output(s).",
        ),
    ],
)
def test_node_errors_name_node_and_class(toy, cache, tmp_path, failure, message):
    healthy = api(("2", "ToyNumber", {"value": 1.0}), ("3", "ToyNumberSink", {"number": ["2", 0]}))
    prompt = {**healthy, "9": {"class_type": "ToyFailing", "inputs": {"failure": failure}}}
    with pytest.raises(NodeExecutionError) as raised:
        run(prompt, toy, cache, tmp_path)
    assert str(raised.value) == message
    assert raised.value.node_id == "9" and raised.value.class_type == "ToyFailing"
    assert call_log().names() == ["ToyNumber", "ToyNumberSink", "ToyFailing"]
    # what finished before the failure stays cached
    assert run(healthy, toy, cache, tmp_path).cached == ("2", "3")
