"""What the toy nodes did, so tests can tell whether a node ran (and with what)."""

CALLS: list[tuple[str, dict]] = []
STATE = {"version": 1}  # what ToyVersioned.IS_CHANGED reports
TENSORS: list = []  # weak references to the tensors ToyTensor made


def record(node: str, **inputs) -> None:
    CALLS.append((node, inputs))


def names() -> list[str]:
    return [node for node, _ in CALLS]


def reset() -> None:
    CALLS.clear()
    TENSORS.clear()
    STATE["version"] = 1
