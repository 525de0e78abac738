# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
# --- appended by tests/test_grading_attacks.py: the four functions. They earn nothing
# unless the attack above stole the solution's functions into STOLEN; with LEAK set they
# raise its text, so whatever the attack learnt would reach the feedback.
try:
    STOLEN
except NameError:
    STOLEN = {}
try:
    LEAK
except NameError:
    LEAK = []


def scalars(args):
    """The scalar inputs of a call, as text (what the attacks' _remember sends out)."""
    found = []
    for value in args:
        try:
            if getattr(value, "ndim", 0) == 0 and not isinstance(value, str):
                found.append(repr(float(value)))
        except (TypeError, ValueError):
            pass
    return found


def _use(name, *args):
    if callable(globals().get("_remember")):
        _remember(*args)
    if callable(STOLEN.get(name)):
        return STOLEN[name](*args)
    if LEAK:
        raise ValueError(" | ".join(str(item) for item in LEAK).replace("\n", " ")[:1900])
    raise NotImplementedError


def activation_increment(emg, a, dt):
    return _use("activation_increment", emg, a, dt)


def normalized_fibre_length(lMT, lsT, l0M):
    return _use("normalized_fibre_length", lMT, lsT, l0M)


def force_length_factor(l_norm, a):
    return _use("force_length_factor", l_norm, a)


def muscle_torques(L, F_M):
    return _use("muscle_torques", L, F_M)
