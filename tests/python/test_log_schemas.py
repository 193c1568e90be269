"""Every message of every shipped scenario's log validates against its channel's JSON
Schema, read by the `mcap` package and checked by `jsonschema`: readers other than the
writer's own code path."""

import json

import jsonschema
import pytest
from mcap.reader import make_reader

import softctl

NAMES = [name for name, _ in softctl.scenarios()]


@pytest.mark.parametrize("name", NAMES)
def test_every_message_of_a_shipped_scenarios_log_validates_against_its_schema(name, tmp_path):
    path = tmp_path / "run.mcap"
    # Three simulated seconds hold every channel and message kind of the run; a
    # scenario's payload events are moved into them (attached at 1 s, removed at 2 s),
    # so the payload's scene entity and the events' log messages are checked too.
    overrides = ["duration_s=3.0", "log.mcap=true", f'log.path="{path}"']
    if "pick_place" in name or "soak" in name:
        overrides.append("events=[{t_s = 1.0, payload_lb = 3.0}, {t_s = 2.0, payload_kg = 0.0}]")
    softctl.run(name, overrides=overrides)
    validators = {}
    counts = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema", channel.topic
            assert channel.message_encoding == "json", channel.topic
            if schema.id not in validators:
                document = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(document, jsonschema.Draft202012Validator)
                cls.check_schema(document)
                validators[schema.id] = cls(document)
            errors = list(validators[schema.id].iter_errors(json.loads(message.data)))
            assert not errors, f"{channel.topic} at {message.log_time} ns: {errors[0].message}"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    robot = name.split("/")[0]
    for topic in ["state", "measurement", "reference", "input", "controller"]:
        assert counts.get(f"/{robot}/{topic}", 0) > 0, (topic, counts)
    assert counts.get("/tf", 0) > 0 and counts.get("/scene", 0) > 0, counts
    if "pick_place" in name or "soak" in name:
        assert counts.get("/events", 0) == 2, counts


def test_a_message_that_breaks_its_schema_is_caught():
    # The check can fail: a number where the schema says number passes, null does not.
    schema = {"type": "object", "properties": {"q_rad": {"type": "number"}}, "required": ["q_rad"]}
    v = jsonschema.Draft202012Validator(schema)
    assert not list(v.iter_errors({"q_rad": 0.5}))
    assert list(v.iter_errors({"q_rad": None}))
