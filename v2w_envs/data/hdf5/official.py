"""Official LIBERO files: which paper task a file holds, from its instruction, BDDL name or file name."""

from __future__ import annotations

import os

from v2w_envs import protocol
from v2w_envs.data.hdf5.layout import FILE_SUFFIX, DemoFileError


def normalize_instruction(text: str) -> str:
    return " ".join(str(text).strip().strip('"').strip().lower().split())


def resolve_libero_instruction(instruction: str, suite_hint: str | None = None) -> tuple[str, int]:
    """(suite, paper task id) of a LIBERO instruction; raises naming the known tasks."""
    text = normalize_instruction(instruction)
    hits = [(s, i) for s, tasks in protocol.LIBERO_TASKS.items() for i, t in enumerate(tasks) if t == text]
    if suite_hint is not None:
        in_suite = [h for h in hits if h[0] == suite_hint]
        hits = in_suite or hits
    if len(hits) == 1:
        return hits[0]
    if len(hits) > 1:
        raise DemoFileError(
            f"instruction {text!r} belongs to several suites ({', '.join(s for s, _ in hits)}); "
            "name the suite (the file's bddl_file_name or its folder, e.g. libero_goal)"
        )
    raise DemoFileError(
        f"instruction {text!r} is not one of the paper's 40 LIBERO tasks (suites "
        f"{', '.join(protocol.LIBERO_TASKS)}); only LIBERO spatial/object/goal/10 files can be read"
    )


def suite_from_names(*texts) -> str | None:
    for text in texts:
        if not text:
            continue
        for native, suite in sorted(protocol.LIBERO_SUITE_ALIASES.items(), key=lambda kv: -len(kv[0])):
            if native in str(text):
                return suite
    return None


def instruction_from_filename(path: str) -> str:
    # Official names: "turn_on_the_stove_demo.hdf5", "KITCHEN_SCENE3_turn_on_the_stove_demo.hdf5".
    stem = os.path.basename(path)
    stem = stem[: -len(FILE_SUFFIX)] if stem.endswith(FILE_SUFFIX) else os.path.splitext(stem)[0]
    words = stem.split("_")
    while words and (words[0].isupper() or words[0].isdigit()):
        words.pop(0)
    return " ".join(words)


