"""The examples in the public modules' docstrings run and give what they show."""

import doctest
import importlib

import pytest

MODULES = ["mutualmocap.geometry", "mutualmocap.camera", "mutualmocap.correction",
           "mutualmocap.skeleton", "mutualmocap.synth", "mutualmocap.synth.analytic",
           "mutualmocap.synth.motion", "mutualmocap.synth.mesh_renderer", "mutualmocap.synth.room",
           "mutualmocap.synth.bvh", "mutualmocap.synth.procedural", "mutualmocap.synth.sensor_noise",
           "mutualmocap.parts", "mutualmocap.synth.makehuman", "mutualmocap.synth.capsule_body",
           "mutualmocap.synth.headset", "mutualmocap.synth.scenarios", "mutualmocap.io.recording"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples in {name} failed"
