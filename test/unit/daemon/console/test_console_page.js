// SPDX-License-Identifier: BSD-3-Clause
//
// The web console page's own logic (daemon/console/console.html), without a browser: its script
// exports its pure functions when there is no `document`. What a payload becomes on the page,
// what it skips, and the map's colours, from the console's HTTP API (daemon/README.md).
//
// usage: node test_console_page.js console.html
"use strict";
const assert = require("assert");
const fs = require("fs");

const html = fs.readFileSync(process.argv[2], "utf8");
const start = html.indexOf("<script>"), end = html.indexOf("</script>", start);
assert(start > 0 && end > start, "the page has no inline script");
const mod = { exports: {} };
new Function("module", html.slice(start + "<script>".length, end))(mod);
const P = mod.exports;
let passed = 0;
function test(name, f) {
  f();
  passed++;
  console.log("ok   " + name);
}

const T0 = 1.7e12; // ms
const STATE = {
  console: { prefix: "lodestone", broker: "127.0.0.1:1883", connected: true, messages: 9, malformed: 0 },
  topics: {
    "lodestone/gateway/gw1/status": { payload: { gateway: "gw1", state: "online" }, age_s: 3 },
    "lodestone/gateway/gw1/stats": { payload: { connections: 2, map_version: "7" }, age_s: 1 },
    "lodestone/device/phone-a/pose": { payload: { device_id: "phone-a", time_us: "1000", theta: 0.5,
      position: { x: 2, y: 3, z: 1.2 }, sigma_xy: 0.1, status: "POSE_TRACKING" }, age_s: 0.5 },
    "lodestone/device/phone-a/session": { payload: { state: "connected", gateway: "gw1" }, age_s: 9 },
    "lodestone/beacon/1/info": { payload: { id: 1, position: { x: 0.4, y: 0.4, z: 2.5 } }, age_s: 60 },
    "lodestone/beacon/1/health": { payload: { id: 1, attempts: 100, successes: 95 }, age_s: 2 },
    "lodestone/beacon/3/info": { payload: { id: 3, position: { x: 9, y: 7, z: 2.5 } }, age_s: 60 },
    "lodestone/beacon/3/health": { payload: { id: 3, attempts: 100, successes: 40 }, age_s: 2 },
    "lodestone/content/lamp": { payload: { id: "lamp", pose: { position: { x: 1.5, y: 2 } },
      payload: Buffer.from("desk lamp").toString("base64"), owner: "phone-a", version: 2 }, age_s: 5 },
    "lodestone/map/version": { payload: { version: 12, cells: 2, cell_m: 0.3 }, age_s: 5 },
  },
  map: { cell_m: 0.3, segments: 2, version: 12,
         cells: [[0, 0, 80 * Math.PI / 180, 4, 1], [1, 0, 100 * Math.PI / 180, 4, 1],
                 [2, "x", 0, 1, 1], "junk", [3, 0, 0]] },
};

test("the served state becomes devices, beacons, gateways, anchors and map cells", () => {
  const m = P.applyState(null, STATE, T0);
  assert.strictEqual(m.errors, 0, m.lastError);
  assert.deepStrictEqual(Object.keys(m.devices), ["phone-a"]);
  assert.deepStrictEqual(Object.keys(m.beacons).sort(), ["1", "3"]);
  assert.strictEqual(m.gateways.gw1.status.state, "online");
  assert.strictEqual(m.devices["phone-a"].pose.pos.x, 2);
  // ages: a topic 0.5 s old was received 500 ms before the state arrived
  assert.strictEqual(m.devices["phone-a"].poseAt, T0 - 500);
  // the two well-formed cells of five
  assert.strictEqual(m.map.cells.length, 2);
  assert.strictEqual(P.cellSize(m), 0.3);
});

test("a page loaded late starts with the console's trail; a page's own trail goes on", () => {
  const st = JSON.parse(JSON.stringify(STATE));
  // the console kept three positions of phone-a, the last the pose itself (time_us 1000)
  st.topics["lodestone/device/phone-a/pose"].trail = [[0, 3, 4, "800"], [1, 3, 2, "900"], [2, 3, 0.5, "1000"], ["bad"]];
  const m = P.applyState(null, st, T0), tr = m.devices["phone-a"].trail;
  assert.deepStrictEqual(tr.map((q) => [q.x, q.y, q.t, q.tus]),
    [[0, 3, T0 - 4000, "800"], [1, 3, T0 - 2000, "900"], [2, 3, T0 - 500, "1000"]]); // the pose not twice
  // the same state again while the page runs: the page's trail, with its own later points, stays
  P.applyTopic(m, "lodestone/device/phone-a/pose", { status: "POSE_TRACKING", time_us: "1100",
    position: { x: 2.5, y: 3 } }, T0 + 100);
  const st2 = JSON.parse(JSON.stringify(st)), p2 = st2.topics["lodestone/device/phone-a/pose"];
  p2.payload.time_us = "1200"; p2.payload.position.x = 3; p2.age_s = 0;
  p2.trail = [[2, 3, 0.7, "1000"], [3, 3, 0, "1200"]];
  const m2 = P.applyState(m, st2, T0 + 200);
  assert.deepStrictEqual(m2.devices["phone-a"].trail.map((q) => q.tus), ["800", "900", "1000", "1100", "1200"]);
  // a console from before trails were served: the pose alone
  assert.strictEqual(P.applyState(null, STATE, T0).devices["phone-a"].trail.length, 1);
});

test("beacon health: a fresh report at >= 80% is ok, a lower rate or an older one not", () => {
  const m = P.applyState(null, STATE, T0);
  assert.strictEqual(P.beaconState(m.beacons["1"], T0), "ok");
  assert.strictEqual(P.beaconState(m.beacons["3"], T0), "warn"); // 40%
  assert.strictEqual(P.beaconState(m.beacons["1"], T0 + 40000), "warn"); // 42 s old
  assert.strictEqual(P.beaconState({ info: {} }, T0), "none");
});

test("a content-only session is an editor, not a phone without a pose; a phone without one is greyed", () => {
  const m = P.newModel();
  const session = (dev, caps, state) => P.applyTopic(m, "lodestone/device/" + dev + "/session",
    { device: dev, session: "s1", state: state || "connected", gateway: "gw1", role: "console", capabilities: caps }, T0);
  session("console-1", ["content"]);
  session("phone-b", ["vio", "mag", "ranges", "pose"]);
  session("old", []); // a gateway from before capabilities were published names none
  assert.strictEqual(P.isEditor(m.devices["console-1"]), true);
  assert.strictEqual(P.deviceStale(m.devices["console-1"], T0 + 60000), false); // it never has a pose
  assert.strictEqual(P.isEditor(m.devices["phone-b"]), false);
  assert.strictEqual(P.deviceStale(m.devices["phone-b"], T0), true); // no pose yet
  assert.strictEqual(P.isEditor(m.devices.old), false);
  assert.strictEqual(P.deviceStale(m.devices.old, T0), true);
  P.applyTopic(m, "lodestone/device/phone-b/pose", { status: "POSE_TRACKING", position: { x: 1, y: 1 } }, T0);
  assert.strictEqual(P.deviceStale(m.devices["phone-b"], T0 + 5000), false);
  assert.strictEqual(P.deviceStale(m.devices["phone-b"], T0 + 11000), true); // a pose older than 10 s
  session("console-1", ["content"], "disconnected");
  assert.strictEqual(P.deviceStale(m.devices["console-1"], T0), true);
});

test("an initializing filter draws no position; a tracking one leaves a trail", () => {
  const m = P.newModel();
  P.applyTopic(m, "lodestone/device/p/pose", { status: "POSE_INITIALIZING", position: { x: 0, y: 0 } }, T0);
  assert.strictEqual(m.devices.p.pose.pos, null);
  assert.strictEqual(m.devices.p.trail.length, 0);
  assert.strictEqual(P.worldBounds(m), null); // nothing to fit the view to
  for (let i = 0; i < 250; i++) {
    P.applyTopic(m, "lodestone/device/p/pose", { status: "POSE_TRACKING", time_us: String(i),
      position: { x: i * 0.1, y: 1 } }, T0 + i);
  }
  const trail = m.devices.p.trail;
  assert.strictEqual(trail.length, 200); // the last 200
  assert.strictEqual(trail[0].x, 50 * 0.1);
  // the same pose again (same time_us: a reconnect's repeat) is one trail point
  P.applyTopic(m, "lodestone/device/p/pose", { status: "POSE_TRACKING", time_us: "249", position: { x: 24.9, y: 1 } }, T0 + 300);
  assert.strictEqual(trail.length, 200);
  assert.strictEqual(trail[199].t, T0 + 249);
});

test("a cleared retained message takes its piece away", () => {
  const m = P.applyState(null, STATE, T0);
  P.applyTopic(m, "lodestone/content/lamp", null, T0);
  assert(!m.anchors.lamp);
  P.applyTopic(m, "lodestone/beacon/3/info", null, T0);
  P.applyTopic(m, "lodestone/beacon/3/health", null, T0);
  assert.deepStrictEqual(Object.keys(m.beacons), ["1"]);
});

test("the map's colours: each cell against the weighted circular mean, clamped at the span", () => {
  const map = P.parseMap(STATE.map);
  assert(Math.abs(map.mean - Math.PI / 2) < 1e-12, map.mean); // 80° and 100°, equal weights
  const [a, b] = map.cells;
  assert(Math.abs(a.dev + 10 * Math.PI / 180) < 1e-12 && Math.abs(b.dev - 10 * Math.PI / 180) < 1e-12);
  // symmetric about the mean's green (120): −10° of ±30° is 40 hue steps towards blue
  assert(Math.abs(P.devHue(a.dev) - 160) < 1e-9 && Math.abs(P.devHue(b.dev) - 80) < 1e-9);
  assert.strictEqual(P.devHue(Math.PI), 0); // beyond the span: clamped, not wrapped
  assert.strictEqual(P.devHue(-Math.PI), 240);
  // a mean across ±180° wraps: 170° and −170° average to 180°, each 10° from it
  const w = P.parseMap({ cell_m: 0.3, cells: [[0, 0, 170 * Math.PI / 180, 1, 1], [1, 0, -170 * Math.PI / 180, 1, 1]] });
  assert(Math.abs(Math.abs(w.mean) - Math.PI) < 1e-9, w.mean);
  assert(Math.abs(Math.abs(w.cells[0].dev) - 10 * Math.PI / 180) < 1e-9);
  // opacity grows with consistency and weight, and a single sample stays visible
  assert(P.cellAlpha(1, 5) > P.cellAlpha(0.5, 5) && P.cellAlpha(0.5, 5) > P.cellAlpha(0.5, 1));
  assert(P.cellAlpha(0, 0) > 0);
});

test("garbage never throws out of a message handler", () => {
  const m = P.applyState(null, STATE, T0);
  const payloads = [null, 5, "s", [], {}, { position: 5 }, { position: null, status: 99 },
    { sigma_xy: "NaN", theta: {} }, { pose: "x" }, { cells: "y" }];
  const topics = ["lodestone/device/q/pose", "lodestone/device/q/stats", "lodestone/beacon/9/health",
    "lodestone/beacon/9/info", "lodestone/content/z", "lodestone/map/version",
    "lodestone/gateway/g/stats", "lodestone/x", "other/y", "", undefined, 5, null];
  for (const p of payloads) for (const t of topics) P.applyTopic(m, t, p, T0);
  for (const s of [null, 1, "x", [], { topics: 5, map: "y", console: [] }, { topics: { a: null } }]) {
    P.applyState(m, s, T0);
  }
  P.worldBounds(m);
  assert.strictEqual(m.errors, 0, m.lastError);
});

test("content payloads: text is shown as text, anything else by its size", () => {
  assert.strictEqual(P.payloadLabel(Buffer.from("desk lamp").toString("base64")), "“desk lamp”");
  assert.strictEqual(P.payloadLabel(Buffer.from([0, 1, 2, 255]).toString("base64")), "4 bytes (binary)");
  assert.strictEqual(P.payloadLabel("!!!"), "(not base64)");
  assert.strictEqual(P.payloadLabel(""), "(empty)");
});

test("the view fits everything inside the canvas's margins, and screen and world invert", () => {
  const m = P.applyState(null, STATE, T0);
  const b = P.worldBounds(m);
  assert.deepStrictEqual([b.minx, b.miny, b.maxx, b.maxy], [0, 0, 9, 7]);
  const W = 800, H = 600, margin = [50, 140, 50, 30]; // top, right, bottom, left
  const v = P.fitView(b, W, H, margin);
  for (const [x, y] of [[b.minx, b.miny], [b.maxx, b.maxy]]) {
    const [sx, sy] = P.toScreen(v, W, H, x, y);
    assert(sx >= margin[3] - 1e-6 && sx <= W - margin[1] + 1e-6 && sy >= margin[0] - 1e-6 &&
           sy <= H - margin[2] + 1e-6, [x, y, sx, sy]);
    const [wx, wy] = P.toWorld(v, W, H, sx, sy);
    assert(Math.abs(wx - x) < 1e-9 && Math.abs(wy - y) < 1e-9);
  }
  const [, yTop] = P.toScreen(v, W, H, 0, b.maxy), [, yBottom] = P.toScreen(v, W, H, 0, b.miny);
  assert(yTop < yBottom, "y is up");
});

test("an edit's form carries every byte as it is, and an anchor's edit keeps what is not moved", () => {
  // decoded as application/x-www-form-urlencoded does (the console's parse_form): %XX, + is space
  const decode = (body) => {
    const out = {};
    for (const kv of body.split("&")) {
      const [k, v] = kv.split("=");
      const bytes = [];
      for (let i = 0; i < v.length; i++) {
        if (v[i] === "%") { bytes.push(parseInt(v.slice(i + 1, i + 3), 16)); i += 2; } else bytes.push(v.charCodeAt(i));
      }
      out[decodeURIComponent(k)] = Buffer.from(bytes);
    }
    return out;
  };
  const f = decode(P.editForm({ id: "lamp", x: -1.5, payload: "a&b=c #é+", bin: Uint8Array.from([0, 38, 255]), none: null }));
  assert.deepStrictEqual(Object.keys(f), ["id", "x", "payload", "bin"]);
  assert.strictEqual(f.x.toString(), "-1.5");
  assert.strictEqual(f.payload.toString("utf8"), "a&b=c #é+");
  assert.deepStrictEqual([...f.bin], [0, 38, 255]);
  assert(!/[^A-Za-z0-9._%=&-]/.test(P.editForm({ p: "a b/?+&=" })), "reserved characters are escaped");

  const lamp = { id: "lamp", version: 4, payload: Buffer.from("desk lamp").toString("base64"),
    pose: { position: { x: 1.5, y: 2, z: 0.8 }, orientation: { w: 0.5, x: 0.5, y: 0.5, z: 0.5 } } };
  assert.deepStrictEqual(P.anchorEdit(lamp, 3, 4), { id: "lamp", version: 4, x: 3, y: 4, z: 0.8,
    qw: 0.5, qx: 0.5, qy: 0.5, qz: 0.5, payload: "desk lamp" });
  // proto3 JSON leaves defaults out: no orientation is the identity, no version is 0
  const bare = P.anchorEdit({ id: "b", pose: { position: { x: 1 } } });
  assert.deepStrictEqual([bare.version, bare.x, bare.y, bare.qw, bare.qx, bare.payload], [0, 1, 0, 1, 0, ""]);
  // a binary payload stays bytes, to go back as it came
  const bin = P.anchorEdit({ id: "c", payload: Buffer.from([0, 200]).toString("base64") });
  assert(bin.payload instanceof Uint8Array);
  assert.deepStrictEqual([...bin.payload], [0, 200]);
  assert.strictEqual(P.payloadText(Buffer.from([0xff]).toString("base64")), null);
});

test("a heading turns an anchor about the vertical and keeps its tilt", () => {
  const close = (a, b, what) => assert(Math.abs(a - b) < 1e-9, what + ": " + a + " vs " + b);
  const wrap = (a) => Math.atan2(Math.sin(a), Math.cos(a));
  // a rotation with every part: 30° about x (a tilt), then 50° about z
  const t = [Math.cos(Math.PI / 12), Math.sin(Math.PI / 12), 0, 0];
  const q = P.turnAboutZ(t, 50 * Math.PI / 180);
  close(P.yawOf(q), 50 * Math.PI / 180, "heading after the turn");
  close(Math.hypot(...q), 1, "still a unit quaternion");
  // where the object's z axis points in F_BEAC: its vertical part is the tilt, unchanged by any turn
  const zUp = (r) => { const [w, x, y] = r; return 1 - 2 * (x * x + y * y); };
  for (const d of [-3, -1, 0.5, 2.9]) {
    const r = P.turnAboutZ(q, d);
    close(zUp(r), zUp(t), "tilt after " + d);
    close(wrap(P.yawOf(r) - P.yawOf(q) - d), 0, "heading after " + d);
  }
  close(P.yawOf([1, 0, 0, 0]), 0, "the identity");
  close(P.yawOf(P.turnAboutZ([1, 0, 0, 0], Math.PI / 2)), Math.PI / 2, "a quarter turn");
});

test("heading, pitch and roll: the z-y-x rotation and back, as one rotation", () => {
  const close = (a, b, what) => assert(Math.abs(a - b) < 1e-12, what + ": " + a + " vs " + b);
  const sameRot = (p, q, what) => { // q and -q are the same rotation
    const d = Math.abs(p[0] * q[0] + p[1] * q[1] + p[2] * q[2] + p[3] * q[3]);
    close(d, 1, what);
  };
  const mul = (a, b) => [a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
    a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
    a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
    a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]];
  const axis = (k, a) => { const q = [Math.cos(a / 2), 0, 0, 0]; q[k] = Math.sin(a / 2); return q; };
  for (const [h, p, r] of [[0, 0, 0], [0.3, -0.2, 0.1], [-2.9, 1.2, -3.0], [Math.PI / 2, 0, Math.PI / 2], [1, -1.5, 2]]) {
    const q = P.fromEuler(h, p, r);
    // Rz(h) Ry(p) Rx(r), built from its three turns
    sameRot(q, mul(mul(axis(3, h), axis(2, p)), axis(1, r)), "the product of the turns");
    close(Math.hypot(...q), 1, "a unit quaternion");
    const e = P.eulerOf(q);
    [h, p, r].forEach((v, i) => close(e[i], v, "angle " + i + " of " + [h, p, r]));
    close(e[0], P.yawOf(q), "the heading is yawOf's");
  }
  // a sign facing +y, stood up on its edge: heading 90°, roll 90° is (½, ½, ½, ½)
  P.fromEuler(Math.PI / 2, 0, Math.PI / 2).forEach((v) => close(v, 0.5, "the wall sign"));
  // a heading alone is the turn about z the heading field makes
  sameRot(P.fromEuler(0.7, 0, 0), P.turnAboutZ([1, 0, 0, 0], 0.7), "a heading alone");
  // at pitch 90° heading and roll are one freedom: the angles differ, the rotation does not
  const g = P.fromEuler(0.4, Math.PI / 2, 0.3);
  sameRot(P.fromEuler(...P.eulerOf(g)), g, "gimbal lock");
});

console.log(passed + " passed, 0 failed");
