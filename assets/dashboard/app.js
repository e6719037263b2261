// The beamfix operator dashboard: a plan view in UTM metres of the sensors
// (coloured by health), the live vessels (95 % ellipses, recent tracks, labels),
// an optional reference overlay and coverage raster, a vessel list and the
// connection state. Plain JavaScript on a canvas: no framework, no build step,
// nothing fetched from outside the daemon.
//
// Data: the WebSocket stream (a snapshot on connect, then fix, track, nofix,
// expired and missed messages; docs/api.md), GET api/v1/sensors every few
// seconds for health, GET api/v1/overlay.json once, and the optional
// GET api/v1/coverage.png?plain=true whose pixels span the extent in its
// X-Beamfix-Extent-Utm-M header.
//
// Smooth with hundreds of vessels: messages only update state and mark the view
// dirty; one requestAnimationFrame draws at most once per display frame, labels
// are decluttered on a coarse grid, and the vessel list is rebuilt at most twice
// a second.
"use strict";

(() => {
  // Recent track points kept per vessel on the client, and the spacing below
  // which a new point replaces the newest instead of adding one.
  const TRAIL_POINTS = 120;
  const TRAIL_MIN_STEP_M = 2;
  // A vessel whose newest update is older than this is drawn faded (the
  // daemon's default tracking.stale_after_s).
  const STALE_AFTER_S = 10;
  const SENSOR_POLL_MS = 2000;
  const LIST_REFRESH_MS = 500;
  const RECONNECT_MAX_MS = 10000;
  const MS_PER_KN = 1852 / 3600;

  const $ = (id) => document.getElementById(id);
  const canvas = $("plan");
  const ctx = canvas.getContext("2d");

  const state = {
    zone: null,
    sensors: [], // {id, e, n, online, hits_total, rate_hz, last_hit_age_s}
    sensorsError: null,
    vessels: new Map(), // emitter -> vessel (see upsert)
    overlay: { status: "loading", features: [] },
    coverage: { status: "checking", image: null, extent: null },
    connection: "connecting",
    messages: 0,
    missed: 0,
    snapshots: 0,
    selected: null,
    view: { cx: 0, cy: 0, scale: 0.5 }, // centre (UTM m) and pixels per metre
    // Until the operator pans or zooms, the view keeps the network and every
    // vessel in sight.
    userMoved: false,
    dirty: true,
    listDirty: true,
    frames: 0,
    lastFrameMs: 0,
    drawn: { vessels: 0, ellipses: 0, sensors: 0, trackPoints: 0, labels: 0, overlay: 0 },
  };

  const options = {
    tracks: () => $("show-tracks").checked,
    labels: () => $("show-labels").checked,
    overlay: () => $("show-overlay").checked,
    coverage: () => $("show-coverage").checked,
    ellipseScale: () => Number($("ellipse-scale").value) || 1,
  };

  const url = (path) => new URL(path, document.baseURI);

  // A read token, when the API needs one ([api] read_tokens): given once in the
  // address's fragment (#token=...), which browsers never send to a server, and
  // kept for this tab's session. REST calls send it as a bearer header, the
  // stream as ?access_token= (a WebSocket handshake cannot carry headers).
  const token = (() => {
    const m = /(?:^#|&)token=([^&]+)/.exec(location.hash);
    if (m) {
      sessionStorage.setItem("beamfix-token", decodeURIComponent(m[1]));
      history.replaceState(null, "", location.pathname + location.search);
    }
    return sessionStorage.getItem("beamfix-token");
  })();
  const api = (path, init = {}) => {
    const headers = new Headers(init.headers || {});
    if (token) headers.set("Authorization", "Bearer " + token);
    return fetch(url(path), { ...init, headers });
  };

  // ---------------------------------------------------------------- state

  function vesselFor(emitter) {
    let v = state.vessels.get(emitter);
    if (!v) {
      v = { emitter, e: null, n: null, sog: null, cog: null, drms: null, ell: null,
            t_ns: null, stale: false, source: null, trail: [], nofix: null,
            receivedMs: 0, ageAtReceiptS: 0 };
      state.vessels.set(emitter, v);
    }
    return v;
  }

  // A track or fix record (both carry easting_m, northing_m, drms_m, ellipse95).
  function applyPosition(v, r, source, ageS) {
    if (!Number.isFinite(r.easting_m) || !Number.isFinite(r.northing_m)) return;
    v.e = r.easting_m;
    v.n = r.northing_m;
    v.sog = Number.isFinite(r.sog_mps) ? r.sog_mps : null;
    v.cog = Number.isFinite(r.cog_deg) ? r.cog_deg : null;
    v.drms = r.drms_m;
    v.ell = r.ellipse95 || null;
    v.t_ns = r.t_ns;
    v.stale = !!r.stale;
    v.source = source;
    v.nofix = null;
    v.receivedMs = performance.now();
    v.ageAtReceiptS = ageS || 0;
    if (!state.zone && r.utm_zone) setZone(r.utm_zone);
    // The trail keeps points at least TRAIL_MIN_STEP_M apart; it is drawn on to
    // the current position.
    const last = v.trail[v.trail.length - 1];
    if (!last || Math.hypot(last[0] - v.e, last[1] - v.n) >= TRAIL_MIN_STEP_M) {
      v.trail.push([v.e, v.n]);
      if (v.trail.length > TRAIL_POINTS) v.trail.splice(0, v.trail.length - TRAIL_POINTS);
    }
  }

  function onSnapshot(msg) {
    state.snapshots += 1;
    const seen = new Set();
    for (const rec of msg.vessels || []) {
      seen.add(rec.emitter);
      const v = vesselFor(rec.emitter);
      if (rec.track) applyPosition(v, rec.track, "track", rec.track.age_s);
      else if (rec.fix) applyPosition(v, rec.fix, "fix", 0);
      if (!rec.track && !rec.fix && rec.last_nofix) v.nofix = rec.last_nofix.reason;
    }
    // The snapshot is the whole truth for this subscription.
    for (const emitter of [...state.vessels.keys()]) {
      if (!seen.has(emitter)) state.vessels.delete(emitter);
    }
  }

  function onMessage(text) {
    let msg;
    try { msg = JSON.parse(text); } catch (e) { console.warn("unparsable message", e); return; }
    state.messages += 1;
    switch (msg.type) {
      case "snapshot": onSnapshot(msg); break;
      case "track": applyPosition(vesselFor(msg.emitter), msg, "track", msg.age_s); break;
      case "fix": {
        const v = vesselFor(msg.emitter);
        // A track, when there is one, is the better estimate; a fix alone is
        // shown until the track starts.
        if (v.source !== "track") applyPosition(v, msg, "fix", 0);
        break;
      }
      case "nofix": {
        const v = vesselFor(msg.emitter);
        v.nofix = msg.reason;
        break;
      }
      case "expired":
        state.vessels.delete(msg.emitter);
        if (state.selected === msg.emitter) state.selected = null;
        break;
      case "missed": state.missed += msg.count || 0; break;
      case "error": console.warn("stream error:", msg.message); break;
      default: break;
    }
    state.dirty = true;
    state.listDirty = true;
  }

  function setZone(zone) {
    state.zone = zone;
    $("zone").textContent = "UTM " + zone;
  }

  // ---------------------------------------------------------------- connection

  let backoffMs = 1000;
  function connect() {
    const wsUrl = url("api/v1/stream");
    if (token) wsUrl.searchParams.set("access_token", token);
    wsUrl.protocol = location.protocol === "https:" ? "wss:" : "ws:";
    setConnection("connecting");
    let socket;
    try { socket = new WebSocket(wsUrl); } catch (e) { scheduleReconnect(); return; }
    socket.onopen = () => { backoffMs = 1000; setConnection("live"); };
    socket.onmessage = (ev) => { if (typeof ev.data === "string") onMessage(ev.data); };
    socket.onclose = (ev) => {
      setConnection("reconnecting", ev.code);
      scheduleReconnect();
    };
  }

  function scheduleReconnect() {
    const wait = backoffMs;
    backoffMs = Math.min(backoffMs * 2, RECONNECT_MAX_MS);
    const el = $("conn");
    el.textContent = "disconnected, retrying in " + Math.round(wait / 1000) + " s";
    setTimeout(connect, wait);
  }

  function setConnection(s, code) {
    state.connection = s;
    const el = $("conn");
    el.dataset.state = s;
    el.textContent = s === "live" ? "live" : s === "connecting" ? "connecting" :
      "disconnected" + (code ? " (" + code + ")" : "");
    state.dirty = true;
  }

  // ---------------------------------------------------------------- REST

  async function pollSensors() {
    try {
      const r = await api("api/v1/sensors", { cache: "no-store" });
      if (!r.ok) throw new Error("HTTP " + r.status);
      const body = await r.json();
      state.sensors = (body.sensors || []).filter((s) => Number.isFinite(s.easting_m))
        .map((s) => ({ id: s.id, e: s.easting_m, n: s.northing_m, online: s.online,
                       hits_total: s.hits_total, rate_hz: s.rate_hz,
                       last_hit_age_s: s.last_hit_age_s, health: s.health || "healthy" }));
      const zone = body.sensors && body.sensors[0] && body.sensors[0].utm_zone;
      if (zone && !state.zone) setZone(zone);
      state.sensorsError = null;
      if (!state.userMoved && state.sensors.length) fit();
    } catch (e) {
      state.sensorsError = String(e.message || e);
    }
    state.dirty = true;
    renderSensorTable();
    setTimeout(pollSensors, SENSOR_POLL_MS);
  }

  async function loadOverlay() {
    const el = $("overlay-status");
    try {
      const r = await api("api/v1/overlay.json", { cache: "no-store" });
      if (!r.ok) throw new Error("HTTP " + r.status);
      const body = await r.json();
      state.overlay.features = body.features || [];
      state.overlay.status = state.overlay.features.length ? "shown" : "none";
      el.textContent = state.overlay.features.length
        ? state.overlay.features.length + " features" : "none configured";
      el.classList.remove("bad");
    } catch (e) {
      state.overlay.status = "unavailable";
      el.textContent = "unavailable";
      el.classList.add("bad");
    }
    state.dirty = true;
  }

  // The coverage raster, when the daemon serves one: its pixels cover exactly
  // the extent in the X-Beamfix-Extent-Utm-M header (e_min,n_min,e_max,n_max),
  // the top row at n_max.
  async function loadCoverage() {
    const el = $("coverage-status");
    const fail = (status, text) => {
      state.coverage = { status, image: null, extent: null };
      el.textContent = text;
      el.classList.toggle("bad", status === "error");
      $("show-coverage").disabled = status === "unavailable";
      state.dirty = true;
    };
    try {
      const r = await api("api/v1/coverage.png?plain=true", { cache: "no-store" });
      if (r.status === 404 || r.status === 501) return fail("unavailable", "unavailable");
      if (!r.ok) return fail("error", "error (HTTP " + r.status + ")");
      const extent = (r.headers.get("X-Beamfix-Extent-Utm-M") || "").split(",").map(Number);
      if (extent.length !== 4 || !extent.every(Number.isFinite) ||
          extent[2] <= extent[0] || extent[3] <= extent[1]) {
        return fail("error", "error (no extent)");
      }
      const image = await createImageBitmap(await r.blob());
      state.coverage = { status: "loaded", image, extent };
      el.textContent = image.width + "×" + image.height + " px";
      el.classList.remove("bad");
      $("show-coverage").disabled = false;
      state.dirty = true;
    } catch (e) {
      fail("error", "error");
    }
  }

  // ---------------------------------------------------------------- view

  function resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
      state.dirty = true;
    }
  }

  // World (UTM m) to canvas pixels, north up.
  function toScreen(e, n) {
    const v = state.view;
    return [(e - v.cx) * v.scale + canvas.width / 2, canvas.height / 2 - (n - v.cy) * v.scale];
  }
  function toWorld(x, y) {
    const v = state.view;
    return [(x - canvas.width / 2) / v.scale + v.cx, v.cy - (y - canvas.height / 2) / v.scale];
  }

  // Fits the sensors and the vessels (or given points) with a margin.
  function fit(points) {
    const pts = points || state.sensors.map((s) => [s.e, s.n]).concat(
      [...state.vessels.values()].filter((v) => v.e !== null).map((v) => [v.e, v.n]));
    if (!pts.length) return;
    let [e0, n0, e1, n1] = [Infinity, Infinity, -Infinity, -Infinity];
    for (const [e, n] of pts) {
      e0 = Math.min(e0, e); e1 = Math.max(e1, e); n0 = Math.min(n0, n); n1 = Math.max(n1, n);
    }
    resize();
    const span = Math.max(e1 - e0, n1 - n0, 50);
    state.view.cx = (e0 + e1) / 2;
    state.view.cy = (n0 + n1) / 2;
    state.view.scale = Math.min(canvas.width / ((e1 - e0) || span), canvas.height / ((n1 - n0) || span)) * 0.8;
    state.dirty = true;
  }

  function zoomAt(x, y, factor) {
    const [e, n] = toWorld(x, y);
    const v = state.view;
    v.scale = Math.min(Math.max(v.scale * factor, 1e-4), 1e4);
    // Keep the world point under the cursor where it was.
    v.cx = e - (x - canvas.width / 2) / v.scale;
    v.cy = n + (y - canvas.height / 2) / v.scale;
    state.userMoved = true;
    state.dirty = true;
  }

  // ---------------------------------------------------------------- drawing

  const COLOURS = { ok: "#3ecf6e", bad: "#ff5b5b", unknown: "#9aa5b1", vessel: "#ffd24a",
                    stale: "#8a7a4a", track: "rgba(255,210,74,0.45)", ellipse: "#4aa8ff",
                    overlay: "#4f6f8c", overlayFill: "rgba(79,111,140,0.18)", text: "#d6e2ec",
                    selected: "#ffffff", excluded: "#ff9f1a" };

  // Online and trusted green; offline red; never heard grey; online but left out
  // of every fix by the integrity monitor (its residuals disagree) orange.
  function sensorColour(s) {
    if (s.hits_total === 0 && !s.online) return COLOURS.unknown;
    if (!s.online) return COLOURS.bad;
    return s.health === "excluded" ? COLOURS.excluded : COLOURS.ok;
  }

  function vesselAgeS(v, now) {
    return v.ageAtReceiptS + (now - v.receivedMs) / 1000;
  }

  function drawOverlay(dpr) {
    let count = 0;
    ctx.lineWidth = 1.5 * dpr;
    ctx.strokeStyle = COLOURS.overlay;
    ctx.fillStyle = COLOURS.overlayFill;
    const path = (ring, close) => {
      ring.forEach(([e, n], i) => {
        const [x, y] = toScreen(e, n);
        if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
      });
      if (close) ctx.closePath();
    };
    const geometry = (g) => {
      if (!g) return;
      const c = g.coordinates;
      ctx.beginPath();
      switch (g.type) {
        case "LineString": path(c, false); ctx.stroke(); break;
        case "MultiLineString": c.forEach((l) => path(l, false)); ctx.stroke(); break;
        case "Polygon": c.forEach((r) => path(r, true)); ctx.fill("evenodd"); ctx.stroke(); break;
        case "MultiPolygon": c.forEach((p) => p.forEach((r) => path(r, true))); ctx.fill("evenodd"); ctx.stroke(); break;
        case "Point": case "MultiPoint":
          (g.type === "Point" ? [c] : c).forEach(([e, n]) => {
            const [x, y] = toScreen(e, n);
            ctx.moveTo(x + 3 * dpr, y);
            ctx.arc(x, y, 3 * dpr, 0, 2 * Math.PI);
          });
          ctx.stroke();
          break;
        case "GeometryCollection": (g.geometries || []).forEach(geometry); return;
        default: return;
      }
      count += 1;
    };
    for (const f of state.overlay.features) geometry(f.geometry);
    return count;
  }

  function drawCoverage() {
    const c = state.coverage;
    if (!c.image) return;
    const [e0, n0, e1, n1] = c.extent;
    const [x0, y0] = toScreen(e0, n1);
    const [x1, y1] = toScreen(e1, n0);
    ctx.globalAlpha = 0.55;
    ctx.drawImage(c.image, x0, y0, x1 - x0, y1 - y0);
    ctx.globalAlpha = 1;
  }

  // Draws every layer; returns what was drawn, for the status line and tests.
  function draw() {
    const t0 = performance.now();
    resize();
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.width, h = canvas.height;
    const drawn = { vessels: 0, ellipses: 0, sensors: 0, trackPoints: 0, labels: 0, overlay: 0 };
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#0d1620";
    ctx.fillRect(0, 0, w, h);

    if (options.coverage()) drawCoverage();
    if (options.overlay()) drawn.overlay = drawOverlay(dpr);
    drawGrid(dpr);

    const now = performance.now();
    const vessels = [...state.vessels.values()].filter((v) => v.e !== null);
    const margin = 50 * dpr;
    const onScreen = (x, y) => x > -margin && y > -margin && x < w + margin && y < h + margin;

    // Recent tracks, one path for all: one stroke call however many vessels.
    if (options.tracks()) {
      // Points closer than a pixel and a half to the last one drawn add
      // nothing visible and are skipped.
      const minStep = 1.5 * dpr;
      ctx.beginPath();
      for (const v of vessels) {
        let px = NaN, py = NaN;
        for (const [e, n] of v.trail) {
          const [x, y] = toScreen(e, n);
          if (Number.isNaN(px)) ctx.moveTo(x, y);
          else if (Math.abs(x - px) + Math.abs(y - py) < minStep) continue;
          else ctx.lineTo(x, y);
          px = x; py = y;
        }
        if (v.trail.length) {
          const [x, y] = toScreen(v.e, v.n);
          ctx.lineTo(x, y);
        }
        drawn.trackPoints += v.trail.length;
      }
      ctx.strokeStyle = COLOURS.track;
      ctx.lineWidth = 1.5 * dpr;
      ctx.stroke();
    }

    // 95 % ellipses, also as one path.
    const k = options.ellipseScale();
    ctx.beginPath();
    for (const v of vessels) {
      if (!v.ell) continue;
      const [x, y] = toScreen(v.e, v.n);
      if (!onScreen(x, y)) continue;
      const a = Math.max(v.ell.semi_major_m * k * state.view.scale, 0.5);
      const b = Math.max(v.ell.semi_minor_m * k * state.view.scale, 0.5);
      // orientation_deg is the major axis clockwise from grid north; on a
      // north-up canvas that is (orientation - 90 degrees) from the x axis.
      const rot = (v.ell.orientation_deg - 90) * Math.PI / 180;
      ctx.moveTo(x + a * Math.cos(rot), y + a * Math.sin(rot));
      ctx.ellipse(x, y, a, b, rot, 0, 2 * Math.PI);
      drawn.ellipses += 1;
    }
    ctx.strokeStyle = COLOURS.ellipse;
    ctx.lineWidth = 1.5 * dpr;
    ctx.stroke();

    // Vessels: a triangle along the course when under way, else a circle; one
    // path per colour (live, stale, selected), so hundreds cost a few calls.
    const labels = [];
    const r = 6 * dpr;
    const marker = (v, x, y) => {
      if (v.sog !== null && v.sog > 0.3 && v.cog !== null) {
        const c = v.cog * Math.PI / 180;
        const fx = Math.sin(c), fy = -Math.cos(c);
        ctx.moveTo(x + fx * r * 1.6, y + fy * r * 1.6);
        ctx.lineTo(x - fx * r + fy * r * 0.8, y - fy * r - fx * r * 0.8);
        ctx.lineTo(x - fx * r - fy * r * 0.8, y - fy * r + fx * r * 0.8);
        ctx.closePath();
      } else {
        ctx.moveTo(x + r * 0.7, y);
        ctx.arc(x, y, r * 0.7, 0, 2 * Math.PI);
      }
    };
    for (const v of vessels) {
      const [x, y] = toScreen(v.e, v.n);
      if (!onScreen(x, y)) continue;
      const stale = v.stale || vesselAgeS(v, now) > STALE_AFTER_S;
      labels.push({ v, x, y, stale });
    }
    for (const [group, fill, outline, width] of [
      [labels.filter((l) => !l.stale && l.v.emitter !== state.selected), COLOURS.vessel, "#000", 1],
      [labels.filter((l) => l.stale && l.v.emitter !== state.selected), COLOURS.stale, "#000", 1],
      [labels.filter((l) => l.v.emitter === state.selected), COLOURS.vessel, COLOURS.selected, 2],
    ]) {
      if (!group.length) continue;
      ctx.beginPath();
      for (const { v, x, y } of group) marker(v, x, y);
      ctx.fillStyle = fill;
      ctx.fill();
      ctx.strokeStyle = outline;
      ctx.lineWidth = width * dpr;
      ctx.stroke();
      drawn.vessels += group.length;
    }

    // Sensors on top: diamonds coloured by health.
    ctx.font = (11 * dpr) + "px system-ui, sans-serif";
    for (const s of state.sensors) {
      const [x, y] = toScreen(s.e, s.n);
      if (!onScreen(x, y)) continue;
      const r = 7 * dpr;
      ctx.beginPath();
      ctx.moveTo(x, y - r); ctx.lineTo(x + r, y); ctx.lineTo(x, y + r); ctx.lineTo(x - r, y);
      ctx.closePath();
      ctx.fillStyle = sensorColour(s);
      ctx.fill();
      ctx.strokeStyle = "#000";
      ctx.lineWidth = dpr;
      ctx.stroke();
      ctx.fillStyle = COLOURS.text;
      ctx.fillText(s.id, x + r + 3 * dpr, y + 4 * dpr);
      drawn.sensors += 1;
    }

    if (options.labels()) drawn.labels = drawLabels(labels, dpr, now);

    if (k !== 1) {
      ctx.font = (12 * dpr) + "px system-ui, sans-serif";
      ctx.fillStyle = COLOURS.ellipse;
      ctx.fillText("95 % ellipses drawn × " + k, 12 * dpr, h - 40 * dpr);
    }
    drawScale();
    state.drawn = drawn;
    state.frames += 1;
    state.lastFrameMs = performance.now() - t0;
    document.body.dataset.vesselsDrawn = drawn.vessels;
    document.body.dataset.ellipsesDrawn = drawn.ellipses;
    document.body.dataset.sensorsDrawn = drawn.sensors;
    $("counts").textContent = state.vessels.size + " vessels · " +
      state.sensors.filter((s) => s.online).length + "/" + state.sensors.length + " sensors online · " +
      state.messages + " messages" + (state.missed ? " · " + state.missed + " missed" : "");
  }

  // Labels: emitter, speed (knots), course, 95 % error. A coarse occupancy grid
  // skips labels that would overlap one already drawn; the selected vessel is
  // always labelled first.
  function drawLabels(labels, dpr, now) {
    const cell = 24 * dpr;
    const used = new Set();
    const lineH = 13 * dpr;
    let count = 0;
    labels.sort((a, b) => (b.v.emitter === state.selected) - (a.v.emitter === state.selected));
    ctx.font = (11 * dpr) + "px system-ui, sans-serif";
    // The overlap test uses an estimated box (the second line is about 30
    // characters of about 6 px), so only labels that are drawn are measured.
    const charW = 6 * dpr;
    for (const { v, x, y, stale } of labels) {
      const lx = x + 10 * dpr, ly = y - 8 * dpr;
      const width = Math.max(v.emitter.length, 30) * charW;
      const cells = [];
      for (let cx = Math.floor(lx / cell); cx <= Math.floor((lx + width) / cell); cx++) {
        for (let cy = Math.floor(ly / cell); cy <= Math.floor((ly + 2 * lineH) / cell); cy++) {
          cells.push(cx + "," + cy);
        }
      }
      if (v.emitter !== state.selected && cells.some((c) => used.has(c))) continue;
      cells.forEach((c) => used.add(c));
      const lines = [v.emitter, describe(v, now)];
      const boxW = Math.max(...lines.map((l) => ctx.measureText(l).width)) + 6 * dpr;
      ctx.fillStyle = "rgba(13,22,32,0.75)";
      ctx.fillRect(lx - 3 * dpr, ly - lineH + 2 * dpr, boxW, 2 * lineH + 2 * dpr);
      ctx.fillStyle = stale ? "#8a98a6" : COLOURS.text;
      lines.forEach((l, i) => ctx.fillText(l, lx, ly + i * lineH));
      count += 1;
    }
    return count;
  }

  function describe(v, now) {
    const parts = [];
    if (v.sog !== null) parts.push((v.sog / MS_PER_KN).toFixed(1) + " kn");
    if (v.cog !== null && v.sog !== null && v.sog > 0.3) parts.push(pad3(v.cog) + "°");
    if (v.ell) parts.push("±" + metres(v.ell.semi_major_m) + " (95 %)");
    const age = vesselAgeS(v, now);
    if (age > STALE_AFTER_S) parts.push(Math.round(age) + " s old");
    return parts.join(" · ");
  }

  const pad3 = (deg) => String(Math.round(((deg % 360) + 360) % 360) % 360).padStart(3, "0");
  function metres(m) {
    if (!Number.isFinite(m)) return "?";
    if (m < 1) return m.toFixed(2) + " m";
    if (m < 100) return m.toFixed(1) + " m";
    return Math.round(m) + " m";
  }

  // A faint 1-2-5 grid of UTM lines, so distances can be read off.
  function drawGrid(dpr) {
    const step = niceStep(120 * dpr / state.view.scale);
    const [e0, n1] = toWorld(0, 0);
    const [e1, n0] = toWorld(canvas.width, canvas.height);
    if ((e1 - e0) / step > 400 || (n1 - n0) / step > 400) return;
    ctx.beginPath();
    for (let e = Math.ceil(e0 / step) * step; e <= e1; e += step) {
      const [x] = toScreen(e, 0);
      ctx.moveTo(x, 0); ctx.lineTo(x, canvas.height);
    }
    for (let n = Math.ceil(n0 / step) * step; n <= n1; n += step) {
      const [, y] = toScreen(0, n);
      ctx.moveTo(0, y); ctx.lineTo(canvas.width, y);
    }
    ctx.strokeStyle = "rgba(127,149,168,0.12)";
    ctx.lineWidth = dpr;
    ctx.stroke();
  }

  function niceStep(m) {
    const p = Math.pow(10, Math.floor(Math.log10(m)));
    const f = m / p;
    return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
  }

  function drawScale() {
    const dpr = window.devicePixelRatio || 1;
    const m = niceStep(100 * dpr / state.view.scale);
    $("scale-bar").style.width = (m * state.view.scale / dpr) + "px";
    $("scale-label").textContent = m >= 1000 ? (m / 1000) + " km" : metres(m).replace(".00", "");
  }

  function frame() {
    if (state.dirty) {
      state.dirty = false;
      draw();
    }
    requestAnimationFrame(frame);
  }

  // ---------------------------------------------------------------- tables

  const escapeHtml = (s) => String(s).replace(/[&<>"']/g,
    (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));

  function renderSensorTable() {
    const rows = state.sensors.map((s) => {
      const colour = sensorColour(s);
      const cls = colour === COLOURS.ok ? "ok" : colour === COLOURS.bad ? "bad"
        : colour === COLOURS.excluded ? "excluded" : "unknown";
      const stateText = !s.online ? (s.hits_total === 0 ? "never heard" : "offline")
        : s.health === "excluded" ? "excluded" : "online";
      const last = s.last_hit_age_s === undefined || s.last_hit_age_s === null ? "–" : Math.round(s.last_hit_age_s) + " s ago";
      return "<tr><td>" + escapeHtml(s.id) + "</td><td class=\"" + cls + "\">" + stateText +
        "</td><td class=\"num\">" + (s.rate_hz || 0).toFixed(1) + "</td><td class=\"num\">" + last + "</td></tr>";
    });
    $("sensors").tBodies[0].innerHTML = rows.join("");
    const online = state.sensors.filter((s) => s.online).length;
    const summary = $("sensor-summary");
    summary.textContent = state.sensorsError ? "not updated: " + state.sensorsError
      : online + " of " + state.sensors.length + " online";
    summary.classList.toggle("bad", !!state.sensorsError || online < state.sensors.length);
  }

  function renderVesselTable() {
    if (!state.listDirty) return;
    state.listDirty = false;
    const now = performance.now();
    const filter = $("filter").value.trim().toLowerCase();
    const list = [...state.vessels.values()]
      .filter((v) => !filter || v.emitter.toLowerCase().includes(filter))
      .sort((a, b) => (a.emitter < b.emitter ? -1 : a.emitter > b.emitter ? 1 : 0));
    const rows = list.map((v) => {
      const age = v.e === null ? null : vesselAgeS(v, now);
      const stale = age !== null && (v.stale || age > STALE_AFTER_S);
      const status = v.nofix ? "<span class=\"bad\">no fix: " + escapeHtml(v.nofix.replace(/_/g, " ")) + "</span>"
        : v.e === null ? "waiting" : stale ? "<span class=\"stale\">stale</span>" : v.source;
      return "<tr data-emitter=\"" + escapeHtml(v.emitter) + "\"" +
        (v.emitter === state.selected ? " class=\"selected\"" : "") + "><td>" + escapeHtml(v.emitter) +
        "</td><td class=\"num\">" + (v.sog === null ? "–" : (v.sog / MS_PER_KN).toFixed(1)) +
        "</td><td class=\"num\">" + (v.cog === null || v.sog === null || v.sog <= 0.3 ? "–" : pad3(v.cog) + "°") +
        "</td><td class=\"num\">" + (v.ell ? metres(v.ell.semi_major_m) : "–") +
        "</td><td class=\"num\">" + (age === null ? "–" : Math.round(age) + " s") +
        "</td><td>" + status + "</td></tr>";
    });
    $("vessels").tBodies[0].innerHTML = rows.join("");
    $("vessel-summary").textContent = list.length === state.vessels.size
      ? state.vessels.size + " tracked" : list.length + " of " + state.vessels.size;
  }

  // ---------------------------------------------------------------- input

  let drag = null;
  canvas.addEventListener("pointerdown", (ev) => {
    drag = { x: ev.clientX, y: ev.clientY, moved: false };
    canvas.setPointerCapture(ev.pointerId);
    canvas.classList.add("dragging");
  });
  canvas.addEventListener("pointermove", (ev) => {
    const dpr = window.devicePixelRatio || 1;
    const rect = canvas.getBoundingClientRect();
    const [e, n] = toWorld((ev.clientX - rect.left) * dpr, (ev.clientY - rect.top) * dpr);
    $("cursor").textContent = (state.zone ? state.zone + " " : "") + "E " + e.toFixed(1) + " m  N " + n.toFixed(1) + " m";
    if (!drag) return;
    const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 2) drag.moved = true;
    state.view.cx -= dx * dpr / state.view.scale;
    state.view.cy += dy * dpr / state.view.scale;
    drag.x = ev.clientX; drag.y = ev.clientY;
    state.userMoved = true;
    state.dirty = true;
  });
  canvas.addEventListener("pointerup", (ev) => {
    canvas.classList.remove("dragging");
    if (drag && !drag.moved) selectAt(ev);
    drag = null;
  });
  canvas.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const dpr = window.devicePixelRatio || 1;
    const rect = canvas.getBoundingClientRect();
    zoomAt((ev.clientX - rect.left) * dpr, (ev.clientY - rect.top) * dpr, Math.exp(-ev.deltaY * 0.0015));
  }, { passive: false });
  window.addEventListener("keydown", (ev) => {
    if (ev.target instanceof HTMLInputElement) return;
    if (ev.key === "f" || ev.key === "F") { state.userMoved = false; fit(); }
    if (ev.key === "+" || ev.key === "=") zoomAt(canvas.width / 2, canvas.height / 2, 1.5);
    if (ev.key === "-") zoomAt(canvas.width / 2, canvas.height / 2, 1 / 1.5);
  });

  function selectAt(ev) {
    const dpr = window.devicePixelRatio || 1;
    const rect = canvas.getBoundingClientRect();
    const x = (ev.clientX - rect.left) * dpr, y = (ev.clientY - rect.top) * dpr;
    let best = null, bestD = 12 * dpr;
    for (const v of state.vessels.values()) {
      if (v.e === null) continue;
      const [vx, vy] = toScreen(v.e, v.n);
      const d = Math.hypot(vx - x, vy - y);
      if (d < bestD) { best = v.emitter; bestD = d; }
    }
    state.selected = best;
    state.dirty = true;
    state.listDirty = true;
  }

  $("vessels").addEventListener("click", (ev) => {
    const row = ev.target.closest("tr[data-emitter]");
    if (!row) return;
    const v = state.vessels.get(row.dataset.emitter);
    state.selected = row.dataset.emitter;
    if (v && v.e !== null) { state.view.cx = v.e; state.view.cy = v.n; state.userMoved = true; }
    state.dirty = true;
    state.listDirty = true;
  });
  $("fit").addEventListener("click", () => { state.userMoved = false; fit(); });
  $("filter").addEventListener("input", () => { state.listDirty = true; renderVesselTable(); });
  for (const id of ["show-tracks", "show-labels", "show-overlay", "show-coverage", "ellipse-scale"]) {
    $(id).addEventListener("change", () => { state.dirty = true; });
  }
  window.addEventListener("resize", () => { state.dirty = true; });

  // ---------------------------------------------------------------- for tests

  // A summary of what is on screen, read by the browser test (and handy in a
  // console): it changes as the stream delivers.
  function summary() {
    let latest = 0;
    for (const v of state.vessels.values()) if (v.t_ns && v.t_ns > latest) latest = v.t_ns;
    return {
      connection: state.connection,
      zone: state.zone,
      messages: state.messages,
      snapshots: state.snapshots,
      missed: state.missed,
      vessels: state.vessels.size,
      emitters: [...state.vessels.keys()].sort(),
      latestTNs: latest,
      positions: Object.fromEntries([...state.vessels.values()].filter((v) => v.e !== null)
        .map((v) => [v.emitter, [v.e, v.n]])),
      sensors: state.sensors.length,
      sensorsOnline: state.sensors.filter((s) => s.online).length,
      frames: state.frames,
      lastFrameMs: state.lastFrameMs,
      drawn: { ...state.drawn },
      overlay: state.overlay.status,
      coverage: state.coverage.status,
      viewScalePxPerM: state.view.scale,
      viewCentreUtmM: [state.view.cx, state.view.cy],
    };
  }

  // Draws `n` synthetic vessels (with full trails, ellipses and labels) for
  // `frames` frames and returns the mean milliseconds per frame; the live
  // vessels are put back afterwards. For the dashboard's performance figure
  // (docs/dashboard.md).
  function benchmark(n, frames, layers) {
    const saved = {};
    for (const [id, on] of Object.entries(layers || {})) {
      saved[id] = $(id).checked;
      $(id).checked = on;
    }
    const live = state.vessels;
    const fake = new Map();
    const e0 = state.view.cx, n0 = state.view.cy;
    const span = Math.min(canvas.width, canvas.height) / state.view.scale / 2;
    for (let i = 0; i < n; i++) {
      const a = (i * 2.399963) % (2 * Math.PI), r = span * Math.sqrt((i + 0.5) / n);
      const v = { emitter: "SIM-" + String(i).padStart(4, "0"), e: e0 + r * Math.cos(a), n: n0 + r * Math.sin(a),
                  sog: 4, cog: (i * 37) % 360, drms: 3, ell: { semi_major_m: 5, semi_minor_m: 2, orientation_deg: i % 180 },
                  t_ns: 0, stale: false, source: "track", trail: [], nofix: null,
                  receivedMs: performance.now(), ageAtReceiptS: 0 };
      for (let k = TRAIL_POINTS; k > 0; k--) v.trail.push([v.e - k * 2 * Math.sin(a), v.n - k * 2 * Math.cos(a)]);
      fake.set(v.emitter, v);
    }
    state.vessels = fake;
    const t0 = performance.now();
    for (let f = 0; f < frames; f++) draw();
    const perFrame = (performance.now() - t0) / frames;
    const drawn = { ...state.drawn };
    state.vessels = live;
    for (const [id, on] of Object.entries(saved)) $(id).checked = on;
    state.dirty = true;
    return { vessels: n, frames, msPerFrame: perFrame, drawn, layers: layers || {} };
  }

  window.beamfixDashboard = { summary, benchmark, fit, reloadCoverage: loadCoverage };

  // ---------------------------------------------------------------- start

  resize();
  connect();
  pollSensors();
  loadOverlay();
  loadCoverage();
  setInterval(() => {
    renderVesselTable();
    // Ages and staleness move with time even without messages.
    state.listDirty = true;
    state.dirty = true;
  }, LIST_REFRESH_MS);
  requestAnimationFrame(frame);
})();
