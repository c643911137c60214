"""Hostile input against a live `make run PORT=8130` (loopback, bounded): oversize, deep and
huge-array bodies, 20 parallel 4 MB bodies, a half-sent body, a big compare, a flat and a
600k-face part mesh, two 64-link arms with self-clearance, long allowed-pair names, far carries, the viewer's
scene of a long trajectory, of 10,000 segments and of the 64-link arms; then memory and a plan. Run from the repository root: .venv/bin/python scripts/hostile_live.py"""
import base64, json, socket, struct, subprocess, sys, time, concurrent.futures as cf
import httpx
sys.path.insert(0, "tests")
from live import descendants, rss_kib
URL = "http://127.0.0.1:8130"
lines = subprocess.run(["pgrep", "-af", "python -m service"], capture_output=True, text=True).stdout.splitlines()
def _serves_here(line: str) -> bool:  # the server of `make run PORT=8130`, not make's shell
    pid, command = line.split()[0], line.split()[1]
    try:
        environ = open(f"/proc/{pid}/environ", "rb").read().split(b"\0")
    except OSError:
        return False
    return command.endswith("python") and b"TANDEM_PORT=8130" in environ
pid = next(int(l.split()[0]) for l in lines if _serves_here(l))
sq = json.load(open("examples/square_two_ur5.json"))
def post(body=None, content=None, path="/v1/plan", timeout=60, headers={"content-type": "application/json"}):
    return httpx.post(URL + path, json=body, content=content, headers=headers, timeout=timeout)
r = post(content=b"[" * 9_000_000); print("9 MB body:", r.status_code)
r = post(content=b"[" * 5000 + b"]" * 5000); print("deep JSON:", r.status_code, r.json()["errors"][0]["loc"])
big = dict(sq, start=[0.1] * 900_000); raw = json.dumps(big).encode(); print("start of 900k values (%.1f MB):" % (len(raw)/1e6), post(content=raw).status_code)
wp = {"position": {"x": 0.0, "y": 0.01, "z": 0.23}, "orientation": {"x": 0.0, "y": 1.0, "z": 0.0, "w": 0.0}}
b3 = dict(sq, start=sq["start"] + [0.0], tasks=[{"type": "move", "waypoints": [wp] * 1000}] * 38)
raw3 = json.dumps(b3).encode()
t = time.monotonic()
with cf.ThreadPoolExecutor(20) as pool:
    codes = sorted(f.result().status_code for f in [pool.submit(post, None, raw3) for _ in range(20)])
print("20 parallel %.1f MB bodies:" % (len(raw3)/1e6), {c: codes.count(c) for c in set(codes)}, "in %.1f s" % (time.monotonic() - t))
h = time.perf_counter(); httpx.get(URL + "/healthz"); print("healthz after: %.1f ms" % ((time.perf_counter() - h) * 1e3))
s = socket.create_connection(("127.0.0.1", 8130)); s.sendall(b"POST /v1/plan HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{"); s.settimeout(15)
print("half-sent body:", s.recv(200).split(b"\r\n")[0]); s.close()
long = dict(sq, timing={"sample_period": 0.001, "velocity_scale": 0.01, "acceleration_scale": 0.01})
t = time.monotonic(); r = post(long, path="/v1/compare", timeout=120)
print("compare at 1 ms, scales 0.01:", r.status_code, "%.1f MB" % (len(r.content)/1e6), "in %.1f s" % (time.monotonic() - t),
      r.json().get("pinv", {}).get("status") if r.status_code == 200 else r.json().get("detail"))
def stl(triangles):  # a binary STL, base64
    data = b"\0" * 80 + struct.pack("<I", len(triangles))
    for tri in triangles:
        data += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *p) for p in tri) + b"\0\0"
    return base64.b64encode(data).decode()
def with_part(part):
    body = json.loads(json.dumps(sq)); body["workcell"]["robots"][0]["tool"]["geometry"] = [part]
    return body
r = post(with_part({"type": "mesh", "data": stl([((0, 0, 0), (.1, 0, 0), (0, .1, 0)), ((.1, 0, 0), (.1, .1, 0), (0, .1, 0))])}))
print("flat part mesh (a plate):", r.status_code, r.json()["errors"][0]["loc"][-2:])
dense = "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\n" + "f 1 2 3\n" * 600_000
t = time.monotonic(); r = post(with_part({"type": "mesh", "format": "obj", "data": base64.b64encode(dense.encode()).decode()}))
print("600k-face OBJ part: %d in %.1f s" % (r.status_code, time.monotonic() - t), r.json()["errors"][0]["msg"])
links = [{"a": 0.05, "alpha": 1.5708 * (-1) ** k, "d": 0.02, "theta_offset": 0, "lower": -3, "upper": 3,
          "velocity": 2, "acceleration": 5} for k in range(64)]
arm = lambda name, x: {"name": name, "description": {"dh": {"convention": "standard", "links": links}},
                       "base": {"position": {"x": x}}, "tool": {"position": {"z": 0.05}}, "link_radius": 0.01}
snakes = {"workcell": {"robots": [arm("l", 0.0), arm("r", 2.0)]}, "secondary": {"self_clearance": 0.01},
          "tasks": [{"type": "approach", "target": {"position": {"z": 0.1}}}]}
t = time.monotonic(); r = post(snakes, timeout=120)
print("two 64-link arms with self-clearance (4,009 self pairs): %d in %.1f s" % (r.status_code, time.monotonic() - t))
names = dict(sq, secondary={"self_clearance": 0.01})
names["workcell"] = dict(sq["workcell"], allowed_collisions=[["left/" + "x" * 250, "left/" + "y" * 250]] * 1024)
t = time.monotonic(); r = post(names)
print("1,024 allowed pairs of 256-char names: %d in %.2f s" % (r.status_code, time.monotonic() - t), r.json()["errors"][0]["loc"])
far = [{"position": {"x": 0.5 + 9.0 * (k % 2), "y": 0.0, "z": 0.5}} for k in range(1000)]
t = time.monotonic(); r = post(dict(sq, tasks=[{"type": "carry", "waypoints": far}] * 8))
print("8 carries of 1,000 waypoints 9 m apart: %d in %.2f s" % (r.status_code, time.monotonic() - t), r.json()["errors"][0]["loc"])
# The viewer's scene: a long trajectory, too many segments, 64-link arms with self-clearance.
names12 = ["left/" + j for j in ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")]
names12 += [n.replace("left/", "right/") for n in names12]
wiggle = [{"positions": [q + 0.001 * (k % 50) for q in sq["start"]], "time_from_start": 0.001 * k} for k in range(40_000)]
long_trajectory = {"joint_names": names12, "points": wiggle, "segments": [{"task": 0, "type": "move", "start_index": 0, "end_index": 39_999}]}
t = time.monotonic(); r = post({"request": sq, "trajectory": long_trajectory}, path="/v1/scene", timeout=120)
print("scene of a 40,000-point trajectory (%.1f MB): %d in %.1f s, %.2f MB back" % (len(json.dumps(long_trajectory)) / 1e6, r.status_code, time.monotonic() - t, len(r.content) / 1e6))
many = dict(long_trajectory, points=wiggle[:10], segments=[{"task": 0, "type": "move", "start_index": 0, "end_index": 9}] * 10_000)
t = time.monotonic(); r = post({"request": sq, "trajectory": many}, path="/v1/scene")
print("scene with 10,000 segments: %d in %.2f s" % (r.status_code, time.monotonic() - t), r.json()["errors"][0]["loc"])
snake_names = [f"{a}/joint{k + 1}" for a in ("l", "r") for k in range(64)]
snake_points = [{"positions": [0.01 * k] * 128, "time_from_start": 0.01 * k} for k in range(300)]
t = time.monotonic(); r = post({"request": snakes, "trajectory": {"joint_names": snake_names, "points": snake_points}}, path="/v1/scene", timeout=120)
print("scene of two 64-link arms with self-clearance, 300 points: %d in %.1f s" % (r.status_code, time.monotonic() - t))
own = rss_kib(pid); total = own + sum(rss_kib(c) for c in descendants(pid))
print("peak RSS: server %d MiB, with workers %d MiB; alive:" % (own / 1024, total / 1024), httpx.get(URL + "/healthz").status_code)
print("a plan afterwards:", post(sq).json()["status"])
