#!/usr/bin/env python3
"""Drives the participant page in a real headless Chromium over the DevTools protocol (on
--remote-debugging-pipe: no network port, no extra packages), by keyboard only.

usage: drive.py CHROMIUM URL PLAN.json OUT_DIR
PLAN: {"practice": [[digit, ...], ...], "trials": [[digit, ...], ...]} — per trial, the digit
key typed for each row (top to bottom; ArrowDown between rows), then Enter.
Writes OUT_DIR/result.json ({"errors": [...], "code": "..."}) and screenshots; exits non-zero
with the reason on failure.
"""
import base64
import json
import os
import subprocess
import sys
import tempfile
import time

chromium, url, plan_path, out_dir = sys.argv[1:5]
plan = json.load(open(plan_path))

profile = tempfile.mkdtemp(prefix="lacelab-chromium-")
to_child_r, to_child_w = os.pipe()
from_child_r, from_child_w = os.pipe()


def child_fds():
    os.dup2(to_child_r, 3)
    os.dup2(from_child_w, 4)


proc = subprocess.Popen(
    [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
     "--disable-background-networking", "--disable-component-update", "--disable-sync",
     "--user-data-dir=" + profile, "--remote-debugging-pipe", "--window-size=1280,1000",
     "about:blank"],
    pass_fds=(3, 4), preexec_fn=child_fds,
    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
os.close(to_child_r)
os.close(from_child_w)
out = os.fdopen(to_child_w, "wb", buffering=0)
inp = os.fdopen(from_child_r, "rb", buffering=0)
buf = b""
next_id = 0
events = []


def read_message():
    global buf
    while b"\0" not in buf:
        chunk = inp.read(65536)
        if not chunk:
            raise RuntimeError("chromium closed the pipe")
        buf += chunk
    msg, buf = buf.split(b"\0", 1)
    return json.loads(msg)


def send(method, params=None, session=None):
    global next_id
    next_id += 1
    msg = {"id": next_id, "method": method, "params": params or {}}
    if session:
        msg["sessionId"] = session
    out.write(json.dumps(msg).encode() + b"\0")
    while True:
        m = read_message()
        if m.get("id") == next_id:
            if "error" in m:
                raise RuntimeError(f"{method}: {m['error']}")
            return m.get("result", {})
        events.append(m)


errors = []


def collect():
    for m in events:
        method = m.get("method")
        if method == "Runtime.exceptionThrown":
            errors.append("exception: " + json.dumps(m["params"]["exceptionDetails"])[:400])
        elif method == "Log.entryAdded" and m["params"]["entry"]["level"] == "error":
            errors.append("log: " + m["params"]["entry"]["text"][:400])
        elif method == "Runtime.consoleAPICalled" and m["params"]["type"] == "error":
            errors.append("console: " + json.dumps(m["params"]["args"])[:400])
    events.clear()


def fail(why):
    collect()
    screenshot("failure")
    json.dump({"errors": errors, "failure": why}, open(os.path.join(out_dir, "result.json"), "w"))
    print("FAIL:", why, errors, file=sys.stderr)
    proc.kill()
    sys.exit(1)


try:
    target = send("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    for domain in ("Page", "Runtime", "Log"):
        send(domain + ".enable", session=session)
    send("Page.navigate", {"url": url}, session=session)
except Exception as e:  # noqa: BLE001
    print("FAIL: could not start the page:", e, file=sys.stderr)
    proc.kill()
    sys.exit(1)


def evaluate(expr):
    r = send("Runtime.evaluate", {"expression": expr, "returnByValue": True}, session=session)
    return r.get("result", {}).get("value")


def screenshot(name):
    try:
        data = send("Page.captureScreenshot", {"format": "png"}, session=session)["data"]
        open(os.path.join(out_dir, name + ".png"), "wb").write(base64.b64decode(data))
    except Exception:  # noqa: BLE001
        pass


def wait(expr, what, timeout=20):
    end = time.time() + timeout
    while time.time() < end:
        if evaluate(expr):
            return
        time.sleep(0.05)
    fail("timed out waiting for " + what)


def visible(screen):
    return f"!document.getElementById('screen-{screen}').hidden"


KEYS = {
    "Enter": ("Enter", 13, "\r"), "ArrowDown": ("ArrowDown", 40, None), " ": ("Space", 32, " "),
}


def key(k):
    if k in KEYS:
        code, vk, text = KEYS[k]
    else:
        code, vk, text = "Digit" + k, ord(k), k
    down = {"type": "keyDown", "key": k, "code": code, "windowsVirtualKeyCode": vk}
    if text:
        down["text"] = text
    send("Input.dispatchKeyEvent", down, session=session)
    send("Input.dispatchKeyEvent", {"type": "keyUp", "key": k, "code": code,
                                    "windowsVirtualKeyCode": vk}, session=session)


def answer(digits, label):
    wait("document.getElementById('preload').hidden", label + ": frames preloaded")
    for row, d in enumerate(digits):
        if row > 0:
            key("ArrowDown")
        key(str(d))
    wait("!document.getElementById('next').disabled", label + ": Next enabled")
    before = evaluate("document.getElementById('progress').textContent")
    key("Enter")
    return before


wait(visible("consent"), "the consent screen")
screenshot("consent")
key(" ")  # the consent box has the focus
wait("!document.getElementById('consent-go').disabled", "Start enabled")
key("Enter")
wait(visible("instructions"), "the instructions")
key("Enter")
for i, digits in enumerate(plan["practice"]):
    wait(visible("trial"), f"practice {i + 1}")
    if i == 0:
        # Next stays disabled until every row is answered.
        wait("document.getElementById('preload').hidden", "practice frames")
        if not evaluate("document.getElementById('next').disabled"):
            fail("Next was enabled before any row was answered")
    before = answer(digits, f"practice {i + 1}")
    wait(f"document.getElementById('progress').textContent !== {json.dumps(before)}"
         " || !document.getElementById('screen-trial').hidden === false", "the next pair")
for i, digits in enumerate(plan["trials"]):
    wait(visible("trial") + f" && document.getElementById('progress').textContent.startsWith('Pair {i + 1} ')",
         f"trial {i + 1}")
    if i == 0:
        screenshot("trial")
    answer(digits, f"trial {i + 1}")
wait(visible("done"), "the done screen")
screenshot("done")
code = evaluate("document.getElementById('code').textContent")
shown = evaluate("!document.getElementById('completion-code').hidden")
collect()
json.dump({"errors": errors, "code": code if shown else None},
          open(os.path.join(out_dir, "result.json"), "w"))
try:
    send("Browser.close")
except Exception:  # noqa: BLE001
    pass
proc.wait(timeout=10)
