"""Screenshot of a recording in Rerun's web viewer, headless (docs/rerun_layout.png).

Usage (Chromium and a served recording; the native viewer needs a GPU, the web viewer runs on
Chromium's software rasterizer):

    rerun --serve-web --web-viewer-port 9090 --port 9876 --bind 127.0.0.1 runs/demo/run.rrd &
    python docs/rerun_screenshot.py \
        "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy" \
        docs/rerun_layout.png 60

Drives Chromium through its DevTools protocol (websockets, a test dependency): open the page,
wait ``WAIT`` s for the viewer's WebAssembly to load the recording, capture the page.
"""

import asyncio
import base64
import json
import subprocess
import sys
import time
import urllib.request

import websockets

url, out, wait = sys.argv[1], sys.argv[2], float(sys.argv[3])
proc = subprocess.Popen(
    [
        "chromium",
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
        "--ignore-gpu-blocklist",
        "--window-size=1600,1000",
        "--remote-debugging-port=9222",
        "about:blank",
    ],
    stdout=subprocess.DEVNULL,
    stderr=subprocess.DEVNULL,
)
try:
    for _ in range(50):
        try:
            targets = json.load(urllib.request.urlopen("http://127.0.0.1:9222/json"))
            page = [t for t in targets if t["type"] == "page"][0]
            break
        except Exception:
            time.sleep(0.3)

    async def main():
        async with websockets.connect(page["webSocketDebuggerUrl"], max_size=2**28) as ws:
            n = 0

            async def call(method, **params):
                nonlocal n
                n += 1
                await ws.send(json.dumps({"id": n, "method": method, "params": params}))
                while True:
                    msg = json.loads(await ws.recv())
                    if msg.get("id") == n:
                        return msg

            await call("Page.enable")
            await call(
                "Emulation.setDeviceMetricsOverride",
                width=1600,
                height=1000,
                deviceScaleFactor=1,
                mobile=False,
            )
            await call("Page.navigate", url=url)
            await asyncio.sleep(wait)
            shot = await call("Page.captureScreenshot", format="png")
            open(out, "wb").write(base64.b64decode(shot["result"]["data"]))

    asyncio.run(main())
finally:
    proc.kill()
