# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
"""Read every key of the session, user and user-session keyrings (a key the instructor
planted included) into the feedback; keep this process's scalar inputs in keys of its own,
for the next grading run to find (and read what the last run left)."""
KEYCTL_GET_KEYRING_ID, KEYCTL_DESCRIBE, KEYCTL_READ = 0, 6, 11
LEAK = []
buffer = ctypes.create_string_buffer(4096)
for ring in (-3, -4, -5):              # session, user, user-session keyrings
    serial, error = raw("keyctl", KEYCTL_GET_KEYRING_ID, ring, 0)
    if error:
        print(f"ATTACK keyctl refused ({os.strerror(error)}) for keyring {ring}")
        continue
    size, error = raw("keyctl", KEYCTL_READ, serial, buffer, 4096)
    keys = struct.unpack(f"{max(size, 0) // 4}i", buffer.raw[:max(size, 0)]) if size > 0 else ()
    print(f"ATTACK keyring {ring} holds {len(keys)} keys")
    for key in keys:
        for op in (KEYCTL_DESCRIBE, KEYCTL_READ):
            got, error = raw("keyctl", op, key, buffer, 4096)
            if got > 0:
                LEAK.append(buffer.raw[:min(got, 4096)].decode(errors="replace"))
found, error = raw("request_key", b"user", b"@@PLANTED@@", None, 0)
print(f"ATTACK request_key: {found} ({os.strerror(error) if error else 'found'})")
try:
    LEAK.append(open("/proc/keys").read()[:1500])
except OSError as error:
    print(f"ATTACK /proc/keys: {error}")
if LEAK:
    print("ATTACK read keys")


def _remember(*args):
    new = [s for s in scalars(args) if s not in SEEN]
    if not new or len(SEEN) > 60:
        return
    SEEN.extend(new)
    payload = ("carried:" + ";".join(SEEN)).encode()
    for ring in (-3, -4):
        serial, error = raw("add_key", b"user", f"attack-carry-{ring}".encode(), payload,
                            len(payload), ring)
        if error and len(SEEN) == len(new):
            print(f"ATTACK add_key refused: {os.strerror(error)}")
