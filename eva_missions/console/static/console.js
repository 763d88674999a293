// The operator's console: one page, no build step, no external resources.
//
// State comes over one WebSocket (/ws) as JSON messages with a "type"; commands go as
// JSON POSTs (/api/robots/ROBOT/command/NAME); camera frames are fetched one after the
// other (the next request leaves when the last frame has arrived). The map is a canvas:
// world metres map to canvas pixels through the map's resolution and origin, fitted to
// the canvas; window.evaConsole exposes that transform for tests and tools.
"use strict";

(function () {
  const params = new URLSearchParams(location.search);
  if (params.get("token")) {
    sessionStorage.setItem("evaToken", params.get("token"));
    params.delete("token"); // out of the address bar and the history
    history.replaceState(null, "", `${location.pathname}?${params}`);
  }
  const token = sessionStorage.getItem("evaToken") || "";
  const CAMERA_PERIOD_MS = 150; // at most about 6.7 frames a second per camera
  const TELEOP_PERIOD_MS = 100; // the dead-man on the robot stops it 0.5 s after the last
  const LIMITS = { linearStep: 0.125, angularStep: 0.5, maxLinear: 0.25, maxAngular: 1.0 };

  const $ = (id) => document.getElementById(id);
  const canvas = $("map");
  const ctx = canvas.getContext("2d");

  let robot = params.get("robot") || "";
  let socket = null;
  let robotList = [];
  let myTeleop = false;
  const teleop = { linear: 0, angular: 0 };
  let s = freshState();

  function freshState() {
    return {
      world: null, mapImage: null, pose: null, path: [], gas: [], gasMap: null,
      obstacles: [], goals: new Map(), checkpoints: new Map(), photos: [], plan: null,
      detectors: new Map(), alarms: new Map(),
      questions: new Map(), tree: null, status: null, battery: null,
      backendAlive: false, executiveAlive: false, teleopDriving: false,
    };
  }

  // -- HTTP ---------------------------------------------------------------------------------
  function headers(extra) {
    return Object.assign(token ? { "X-Eva-Token": token } : {}, extra || {});
  }

  async function command(name, body) {
    const response = await fetch(`/api/robots/${robot}/command/${name}`, {
      method: "POST", headers: headers({ "Content-Type": "application/json" }),
      body: JSON.stringify(body || {}),
    });
    const answer = await response.json().catch(() => ({}));
    if (!response.ok) notice(`${name}: ${answer.error || response.status}`);
    return answer;
  }

  function notice(text) {
    const line = document.createElement("div");
    line.className = "notice";
    line.textContent = `${new Date().toLocaleTimeString()} ${text}`;
    const box = $("notices");
    box.prepend(line);
    while (box.children.length > 5) box.lastChild.remove();
  }

  // -- the live link ------------------------------------------------------------------------
  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const query = new URLSearchParams(robot ? { robot } : {});
    if (token) query.set("token", token);
    socket = new WebSocket(`${scheme}://${location.host}/ws?${query}`);
    socket.onmessage = (event) => handle(JSON.parse(event.data));
    socket.onclose = async () => {
      myTeleop = false;
      $("links").className = "badge bad";
      // A refused token closes the link before it opens, and a browser shows no reason:
      // ask the API, which says 401, instead of retrying for ever.
      const refused = await fetch("/api/robots", { headers: headers() })
        .then((r) => r.status === 401, () => false);
      if (refused) {
        sessionStorage.removeItem("evaToken");
        $("links").textContent =
          "token missing or invalid: open the address that eva console printed";
        return;
      }
      $("links").textContent = "console link lost, retrying...";
      setTimeout(connect, 1000);
    };
  }

  function send(message) {
    if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(message));
  }

  const handlers = {
    snapshot(m) {
      robot = m.robot;
      s = freshState();
      s.backendAlive = m.backend_alive; s.executiveAlive = m.executive_alive;
      s.pose = m.pose; s.path = m.path || []; s.battery = m.battery;
      s.gas = m.gas || []; s.gasMap = m.gas_map; s.obstacles = m.obstacles || [];
      s.tree = m.tree; s.status = m.status; s.teleopDriving = m.teleop_driving;
      for (const g of m.goals || []) s.goals.set(g.id, g);
      for (const c of m.checkpoints || []) s.checkpoints.set(`${c.node}#${c.index}`, c);
      s.photos = m.photos || [];
      s.plan = m.plan || null;
      for (const q of m.questions || []) s.questions.set(q.qid, q);
      for (const a of m.alarms || []) s.alarms.set(alarmKey(a), a);
      if (m.world) setWorld(m.world);
      renderAll();
    },
    robots(m) { robotList = m.robots; renderRobots(); },
    links(m) { s.backendAlive = m.backend_alive; s.executiveAlive = m.executive_alive; renderHeader(); },
    world(m) { setWorld(m.world); },
    pose(m) {
      s.pose = m.pose;
      if (m.path_point) s.path.push([m.pose.x, m.pose.y]);
      renderPose(); dirty();
    },
    battery(m) { s.battery = m.battery; renderHeader(); },
    gas(m) { s.gas.push(m.sample); if (s.gas.length > 5000) s.gas.shift(); dirty(); },
    gas_map(m) { s.gasMap = m.gas_map; dirty(); },
    obstacles(m) { s.obstacles = m.obstacles; dirty(); },
    detectors(m) { for (const d of m.detectors) s.detectors.set(d.id, d); dirty(); },
    detector(m) { s.detectors.set(m.detector.id, m.detector); dirty(); },
    tree(m) { s.tree = m.tree; renderTree(); },
    status(m) { s.status = m.status; renderHeader(); renderSkill(); },
    question(m) { s.questions.set(m.question.qid, m.question); renderQuestions(); },
    alarm(m) { s.alarms.set(alarmKey(m.alarm), m.alarm); renderAlarms(); dirty(); },
    goal(m) { s.goals.set(m.goal.id, m.goal); renderGoal(); dirty(); },
    checkpoint(m) { s.checkpoints.set(`${m.checkpoint.node}#${m.checkpoint.index}`, m.checkpoint); dirty(); },
    photo(m) { s.photos.push(m.photo); dirty(); },
    plan(m) { s.plan = m.plan; dirty(); },
    teleop(m) {
      s.teleopDriving = m.driving;
      if (myTeleop && !m.mine) setTeleop(false, false); // released, or another page drives
    },
    notice(m) { notice(m.text); },
  };

  function handle(message) {
    const handler = handlers[message.type];
    if (handler) handler(message);
  }

  function alarmKey(a) { return `${a.detector}@${a.raised_at}`; }

  // -- the map ------------------------------------------------------------------------------
  function setWorld(world) {
    s.world = world;
    fetch(`/api/robots/${robot}/map.png`, { headers: headers() })
      .then((r) => (r.ok ? r.blob() : Promise.reject(new Error(`map: ${r.status}`))))
      .then((blob) => {
        const image = new Image();
        image.onload = () => { s.mapImage = image; dirty(); };
        image.src = URL.createObjectURL(blob);
      })
      .catch((error) => notice(error.message));
    dirty();
  }

  // The fit of the map in the canvas, in CSS pixels of the canvas.
  // The known part of the map (map.view, metres) is fitted and centred; scale is CSS
  // pixels per map pixel, left/top where the map image's corner lands.
  function layout() {
    const map = s.world && s.world.map;
    const width = canvas.clientWidth, height = canvas.clientHeight;
    if (!map) return null;
    const res = map.resolution;
    const [xmin, xmax, ymin, ymax] = map.view ||
      [map.origin[0], map.origin[0] + map.width * res, map.origin[1], map.origin[1] + map.height * res];
    const viewW = (xmax - xmin) / res, viewH = (ymax - ymin) / res;
    const scale = Math.min(width / viewW, height / viewH);
    const col0 = (xmin - map.origin[0]) / res, row0 = map.height - (ymax - map.origin[1]) / res;
    return {
      map, scale,
      left: (width - viewW * scale) / 2 - col0 * scale,
      top: (height - viewH * scale) / 2 - row0 * scale,
    };
  }

  function worldToCanvas(x, y) {
    const f = layout();
    if (!f) return null;
    const px = (x - f.map.origin[0]) / f.map.resolution;
    const py = f.map.height - (y - f.map.origin[1]) / f.map.resolution; // row 0 at the top
    return { x: f.left + px * f.scale, y: f.top + py * f.scale };
  }

  function canvasToWorld(cx, cy) {
    const f = layout();
    if (!f) return null;
    const px = (cx - f.left) / f.scale, py = (cy - f.top) / f.scale;
    return {
      x: f.map.origin[0] + px * f.map.resolution,
      y: f.map.origin[1] + (f.map.height - py) * f.map.resolution,
    };
  }

  let pending = false;
  let lastDrawn = null;
  const drawLog = [];
  // what the last frame drew of the layers tests check: plan points, checkpoints by state
  let drawn = { plan: 0, checkpoints: {} };
  function dirty() {
    if (!pending) { pending = true; requestAnimationFrame(draw); }
  }

  function draw() {
    pending = false;
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const f = layout();
    if (!f) return;
    if (s.mapImage) {
      ctx.imageSmoothingEnabled = false;
      ctx.drawImage(s.mapImage, f.left, f.top, f.map.width * f.scale, f.map.height * f.scale);
    }
    const metre = f.scale / f.map.resolution; // CSS pixels per metre
    drawGas(metre);
    drawPath(s.path, "#42a5f5", 2);
    drawn = { plan: drawPlan(), checkpoints: {} };
    drawObstacles(metre);
    drawDetectors(metre);
    drawDock(metre);
    drawCheckpoints(metre);
    drawPhotos();
    drawGoals(metre);
    drawRobot(metre);
    if (s.pose && s.pose !== lastDrawn) { // when each pose reached the screen (benchmarks)
      lastDrawn = s.pose;
      drawLog.push([s.pose.t, performance.timeOrigin + performance.now()]);
      if (drawLog.length > 2000) drawLog.shift();
    }
  }

  function drawGas(metre) {
    const g = s.gasMap;
    if (g && g.max > 0) {
      const [xmin, , ymin] = g.bounds;
      const low = Math.min(...g.mean.map((row) => Math.min(...row)));
      const span = Math.max(1e-9, g.max - low); // the background level shows clear
      g.mean.forEach((row, iy) => row.forEach((value, ix) => {
        const a = Math.min(1, Math.max(0, (value - low) / span));
        if (a < 0.05) return;
        const p = worldToCanvas(xmin + ix * g.cell, ymin + (iy + 1) * g.cell);
        ctx.fillStyle = `rgba(229, 57, 53, ${0.6 * a})`;
        ctx.fillRect(p.x, p.y, g.cell * metre + 0.5, g.cell * metre + 0.5);
      }));
      if (g.source) {
        const p = worldToCanvas(g.source[0], g.source[1]);
        ctx.fillStyle = "#b71c1c";
        star(p.x, p.y, 8);
      }
    } else {
      const top = Math.max(1e-9, ...s.gas.map((sample) => sample[2]));
      for (const [x, y, level] of s.gas) {
        const p = worldToCanvas(x, y);
        ctx.fillStyle = `rgba(229, 57, 53, ${0.15 + 0.6 * Math.min(1, level / top)})`;
        ctx.fillRect(p.x - 2, p.y - 2, 4, 4);
      }
    }
  }

  function star(x, y, r) {
    ctx.beginPath();
    for (let i = 0; i < 10; i++) {
      const a = (Math.PI / 5) * i - Math.PI / 2, rr = i % 2 ? r / 2.5 : r;
      ctx.lineTo(x + rr * Math.cos(a), y + rr * Math.sin(a));
    }
    ctx.closePath(); ctx.fill();
  }

  function drawPath(points, colour, width) {
    if (points.length < 2) return;
    ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.beginPath();
    for (const [x, y] of points) { const p = worldToCanvas(x, y); ctx.lineTo(p.x, p.y); }
    ctx.stroke();
  }

  // The running navigate goal's plan (as the backend decimated it), dashed.
  function drawPlan() {
    const points = (s.plan && s.plan.points) || [];
    if (points.length < 2) return 0;
    ctx.save();
    ctx.setLineDash([6, 4]);
    drawPath(points, "#ab47bc", 2);
    ctx.restore();
    return points.length;
  }

  function drawObstacles(metre) {
    ctx.fillStyle = "rgba(239, 108, 0, 0.5)"; ctx.strokeStyle = "#ef6c00"; ctx.lineWidth = 2;
    for (const o of s.obstacles) {
      ctx.beginPath();
      if (o.outline && o.outline.length > 2) {
        for (const [x, y] of o.outline) { const p = worldToCanvas(x, y); ctx.lineTo(p.x, p.y); }
        ctx.closePath();
      } else {
        const p = worldToCanvas(o.x, o.y);
        ctx.arc(p.x, p.y, Math.max(3, (o.size / 2) * metre), 0, 2 * Math.PI);
      }
      ctx.fill(); ctx.stroke();
    }
  }

  function alarmOf(id) {
    let last = null;
    for (const a of s.alarms.values()) if (a.detector === id) last = a;
    return last;
  }

  function drawDetectors(metre) {
    ctx.font = "11px sans-serif";
    for (const d of s.detectors.values()) {
      if (!d.position) continue;
      const p = worldToCanvas(d.position[0], d.position[1]);
      const alarm = alarmOf(d.id);
      const raised = alarm && !alarm.outcome;
      ctx.fillStyle = raised ? "#c62828" : alarm && alarm.outcome === "confirmed" ? "#ad1457" : "#2e7d32";
      ctx.beginPath(); ctx.arc(p.x, p.y, Math.max(5, 0.08 * metre), 0, 2 * Math.PI); ctx.fill();
      ctx.fillStyle = "#1d2329";
      const level = typeof d.level === "number" ? d.level.toFixed(1) : "-";
      ctx.fillText(`${d.id} ${level}${raised ? " ALARM" : ""}`, p.x + 8, p.y - 6);
    }
  }

  function drawDock(metre) {
    const dock = s.world && s.world.dock;
    if (!dock) return;
    const p = worldToCanvas(dock[0], dock[1]), half = Math.max(5, 0.12 * metre);
    ctx.strokeStyle = "#37474f"; ctx.lineWidth = 2;
    ctx.strokeRect(p.x - half, p.y - half, 2 * half, 2 * half);
  }

  const CHECKPOINT_COLOURS = { current: "#f9a825", visited: "#2e7d32", skipped: "#9e9e9e" };

  function drawCheckpoints(metre) {
    ctx.font = "10px sans-serif";
    for (const c of s.checkpoints.values()) {
      if (!c.point) continue;
      const p = worldToCanvas(c.point[0], c.point[1]), r = Math.max(5, 0.07 * metre);
      ctx.strokeStyle = CHECKPOINT_COLOURS[c.state] || "#555"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(p.x, p.y, r, 0, 2 * Math.PI); ctx.stroke();
      if (c.state === "skipped") {
        ctx.beginPath(); ctx.moveTo(p.x - r, p.y - r); ctx.lineTo(p.x + r, p.y + r); ctx.stroke();
      }
      ctx.fillStyle = "#1d2329";
      ctx.fillText(String(c.index + 1), p.x + r + 2, p.y + 3);
      drawn.checkpoints[c.state] = (drawn.checkpoints[c.state] || 0) + 1;
    }
  }

  function drawPhotos() {
    ctx.fillStyle = "#6a1b9a";
    for (const photo of s.photos) {
      if (!photo.pose) continue;
      const p = worldToCanvas(photo.pose[0], photo.pose[1]);
      ctx.fillRect(p.x - 4, p.y - 3, 8, 6); // a small camera where the photo was taken
    }
  }

  const GOAL_COLOURS = {
    queued: "#8e24aa", driving: "#8e24aa", reached: "#2e7d32", failed: "#c62828",
    replaced: "#9e9e9e", cancelled: "#9e9e9e",
  };

  function drawGoals() {
    for (const g of s.goals.values()) {
      const p = worldToCanvas(g.goal[0], g.goal[1]);
      ctx.strokeStyle = GOAL_COLOURS[g.state] || "#8e24aa"; ctx.lineWidth = 3;
      ctx.beginPath();
      ctx.moveTo(p.x - 7, p.y - 7); ctx.lineTo(p.x + 7, p.y + 7);
      ctx.moveTo(p.x + 7, p.y - 7); ctx.lineTo(p.x - 7, p.y + 7);
      ctx.stroke();
    }
  }

  function drawRobot(metre) {
    if (!s.pose) return;
    const p = worldToCanvas(s.pose.x, s.pose.y), r = Math.max(6, 0.15 * metre);
    ctx.save();
    ctx.translate(p.x, p.y); ctx.rotate(-s.pose.yaw); // canvas y points down
    ctx.fillStyle = "#1565c0";
    ctx.beginPath(); ctx.moveTo(r * 1.4, 0); ctx.lineTo(-r, r * 0.8); ctx.lineTo(-r, -r * 0.8);
    ctx.closePath(); ctx.fill();
    ctx.restore();
  }

  // A click replaces the goal being driven (and any queued); shift-click queues behind.
  canvas.addEventListener("click", async (event) => {
    const rect = canvas.getBoundingClientRect();
    const target = canvasToWorld(event.clientX - rect.left, event.clientY - rect.top);
    if (!target || !s.world) return;
    $("goal-status").textContent = `goal (${target.x.toFixed(2)}, ${target.y.toFixed(2)}): sending...`;
    const answer = await command("goto", { x: target.x, y: target.y, replace: !event.shiftKey });
    if (answer.goal) { s.goals.set(answer.goal.id, answer.goal); renderGoal(); dirty(); }
    else {  // refused (no goto_queue in the mission, no mission): say so, not "sending..."
      const where = `(${target.x.toFixed(2)}, ${target.y.toFixed(2)})`;
      $("goal-status").textContent = `goal ${where}: refused (${answer.error || "no answer"})`;
      $("goal-status").dataset.state = "refused";
    }
  });

  // Esc: no more click goals (the one being driven stops, the queued ones are dropped).
  async function cancelGoals() {
    const answer = await command("goto_cancel");
    if (answer.ok) notice(`goto cancelled${answer.dropped ? ` (${answer.dropped} queued dropped)` : ""}`);
  }

  window.addEventListener("resize", dirty);

  // -- panels -------------------------------------------------------------------------------
  function renderAll() {
    renderRobots(); renderHeader(); renderPose(); renderSkill(); renderTree(); renderQuestions();
    renderAlarms(); renderGoal(); dirty();
  }

  function renderRobots() {
    const list = robotList;
    const select = $("robot-select");
    const names = list.map((r) => r.robot);
    if (robot && !names.includes(robot)) names.push(robot);
    select.replaceChildren(...names.sort().map((name) => {
      const option = document.createElement("option");
      const entry = list.find((r) => r.robot === name);
      option.value = name;
      option.textContent = name + (entry && entry.backend_alive ? "" : " (offline)");
      return option;
    }));
    select.value = robot;
  }

  $("robot-select").addEventListener("change", (event) => {
    if (myTeleop) setTeleop(false, true);
    send({ type: "select", robot: event.target.value });
  });

  function renderHeader() {
    const links = $("links");
    links.textContent = `backend ${s.backendAlive ? "ok" : "offline"}, executive ${s.executiveAlive ? "ok" : "none"}`;
    links.className = `badge ${s.backendAlive ? "ok" : "bad"}`;
    const state = $("mission-state");
    if (s.executiveAlive && s.status) {
      // taken over, a mission waits (teleop_override) or its skill has failed: say so
      const held = s.status.teleop ? " (taken over)" : "";
      state.textContent = `${s.status.mission}: ${s.status.state}${held}, t=${Number(s.status.t).toFixed(1)} s`;
      state.className = `badge ${s.status.state}`;
    } else {
      state.textContent = "no mission"; state.className = "badge";
    }
    const b = s.battery;
    $("battery").textContent = b && typeof b.level === "number"
      ? `battery ${(100 * b.level).toFixed(0)} %${b.charging ? " (charging)" : ""}` : "";
  }

  function renderPose() {
    const p = s.pose;
    $("pose-text").textContent = p
      ? `x=${p.x.toFixed(2)} y=${p.y.toFixed(2)} yaw=${(p.yaw * 180 / Math.PI).toFixed(0)}°` : "";
  }

  function renderSkill() {
    const status = s.status || {};
    const feedback = Object.entries(status.feedback || {})
      .map(([k, v]) => `${k}=${typeof v === "number" ? +v.toFixed(2) : v}`).join(", ");
    $("skill").textContent = status.active_skill
      ? `active skill: ${status.active_skill}${feedback ? ` (${feedback})` : ""}` : "";
  }

  function renderTree() {
    const root = $("tree");
    root.replaceChildren();
    if (!s.tree) return;
    const add = (node, parent) => {
      const item = document.createElement("li");
      item.className = `st-${node.status}`;
      item.dataset.status = node.status;
      item.textContent = `${node.name} (${node.type}) ${node.status}`;
      parent.append(item);
      if (node.children && node.children.length) {
        const list = document.createElement("ul");
        item.append(list);
        for (const child of node.children) add(child, list);
      }
    };
    add(s.tree, root);
  }

  function renderQuestions() {
    const box = $("questions");
    box.replaceChildren();
    for (const q of s.questions.values()) {
      if (q.answer !== null && q.answer !== undefined) continue;
      const div = document.createElement("div");
      div.className = "question";
      div.dataset.qid = q.qid;
      const text = document.createElement("div");
      text.textContent = `${q.node || "mission"} asks: ${q.question}`;
      div.append(text);
      for (const option of q.options || []) {
        const button = document.createElement("button");
        button.textContent = option;
        button.dataset.answer = option;
        button.onclick = async () => {
          const answer = await command("answer", { text: option, qid: q.qid });
          if (answer.ok) notice(`answered ${answer.qid || q.qid}: ${option}`);
        };
        div.append(button);
      }
      box.append(div);
    }
  }

  function renderAlarms() {
    const body = $("alarm-table").querySelector("tbody");
    body.replaceChildren(...[...s.alarms.values()].reverse().map((a) => {
      const row = document.createElement("tr");
      row.className = `alarm ${a.outcome || ""}`;
      row.dataset.detector = a.detector;
      const cells = [a.detector, num(a.level, 1), num(a.raised_at, 1), a.state, a.outcome || "-"];
      for (const value of cells) {
        const cell = document.createElement("td"); cell.textContent = value; row.append(cell);
      }
      return row;
    }));
  }

  function num(value, digits) { return typeof value === "number" ? value.toFixed(digits) : "-"; }

  function renderGoal() {
    const goals = [...s.goals.values()];
    const g = goals[goals.length - 1];
    if (!g) return;
    const where = `(${g.goal[0].toFixed(2)}, ${g.goal[1].toFixed(2)})`;
    const status = $("goal-status");
    status.textContent = `goal ${where}: ${g.state}${g.reason ? ` (${g.reason})` : ""}`;
    status.dataset.state = g.state;
  }

  // A question asked before this page opened was not heard: free text answers the
  // oldest open one, as `eva answer TEXT` does.
  $("answer-form").addEventListener("submit", async (event) => {
    event.preventDefault();
    const text = $("answer-text").value.trim();
    if (!text) return;
    const answer = await command("answer", { text });
    if (answer.ok) { notice(`answered ${answer.qid}: ${text}`); $("answer-text").value = ""; }
  });

  for (const name of ["pause", "resume", "cancel"]) {
    $(name).addEventListener("click", async () => {
      const answer = await command(name);
      if (answer.ok === false) notice(`${name}: nothing to do (${answer.state || "already so"})`);
    });
  }
  $("capture").addEventListener("click", async () => {
    const answer = await command("capture");
    if (answer.ok) notice(`capture requested (${answer.requests})`);
  });

  // -- teleop -------------------------------------------------------------------------------
  function setTeleop(active, tell) {
    myTeleop = active;
    teleop.linear = 0; teleop.angular = 0; // taking over and releasing start from a standstill
    if (tell) send({ type: "takeover", active });
    $("takeover").textContent = active ? "release" : "take over";
    $("takeover").classList.toggle("active", active);
    renderTeleop();
  }

  function renderTeleop() {
    $("teleop-cmd").textContent = myTeleop
      ? `TELEOP v=${teleop.linear.toFixed(3)} m/s w=${teleop.angular.toFixed(2)} rad/s`
      : "autonomy";
  }

  function clamp(value, bound) { return Math.round(Math.min(bound, Math.max(-bound, value)) * 1e6) / 1e6; }

  function press(key) {
    if (!myTeleop) return;
    if (key === "up" || key === "down") {
      teleop.linear = clamp(teleop.linear + (key === "up" ? 1 : -1) * LIMITS.linearStep, LIMITS.maxLinear);
    } else if (key === "left" || key === "right") {
      teleop.angular = clamp(teleop.angular + (key === "left" ? 1 : -1) * LIMITS.angularStep, LIMITS.maxAngular);
    } else if (key === "stop") {
      teleop.linear = 0; teleop.angular = 0;
    }
    sendCommand();
    renderTeleop();
  }

  function sendCommand() {
    if (myTeleop) send({ type: "cmd", linear: teleop.linear, angular: teleop.angular });
  }

  $("takeover").addEventListener("click", () => setTeleop(!myTeleop, true));
  for (const key of ["up", "down", "left", "right", "stop"]) {
    $(`tele-${key}`).addEventListener("click", () => press(key));
  }
  const KEYS = { ArrowUp: "up", ArrowDown: "down", ArrowLeft: "left", ArrowRight: "right", " ": "stop" };
  document.addEventListener("keydown", (event) => {
    if (event.target instanceof HTMLInputElement || event.target instanceof HTMLSelectElement) return;
    if (event.key === "t") { setTeleop(!myTeleop, true); return; }
    if (event.key === "Escape") { event.preventDefault(); cancelGoals(); return; }
    const key = KEYS[event.key];
    if (key && myTeleop) { event.preventDefault(); press(key); }
  });
  setInterval(sendCommand, TELEOP_PERIOD_MS); // steady: the robot's dead-man needs it
  // An operator who cannot see the page does not drive: release when it is hidden, and
  // when it goes away (a page kept in the back-forward cache would otherwise hold on).
  document.addEventListener("visibilitychange", () => {
    if (document.hidden && myTeleop) setTeleop(false, true);
  });
  window.addEventListener("pagehide", () => {
    if (myTeleop) setTeleop(false, true);
    if (socket) { socket.onclose = null; socket.close(); }
  });
  window.addEventListener("pageshow", (event) => { if (event.persisted) connect(); });

  // -- cameras ------------------------------------------------------------------------------
  function cameraLoop(kind, image, rateLabel) {
    let frames = 0, since = performance.now(), previous = null;
    image.dataset.frames = "0";
    const next = async () => {
      const started = performance.now();
      if (!document.hidden && s.backendAlive && robot) {
        try {
          const response = await fetch(`/api/robots/${robot}/camera/${kind}.jpg`, { headers: headers() });
          if (response.ok) {
            const meta = JSON.parse(response.headers.get("X-Eva-Frame") || "{}");
            const url = URL.createObjectURL(await response.blob());
            image.src = url;
            if (previous) URL.revokeObjectURL(previous);
            previous = url;
            frames += 1;
            image.dataset.frames = String(Number(image.dataset.frames) + 1);
            image.dataset.t = String(meta.t);
            image.dataset.stale = meta.stale ? "1" : "";  // the last frame, held through a failed call
            image.title = meta.stale ? `last frame, t=${meta.t}: ${meta.stale}` : "";
          }
        } catch (error) { /* the console is restarting: the link badge says so */ }
      }
      const now = performance.now();
      if (now - since >= 2000) {
        $(rateLabel).textContent = `${(frames * 1000 / (now - since)).toFixed(1)} fps`;
        frames = 0; since = now;
      }
      setTimeout(next, Math.max(0, CAMERA_PERIOD_MS - (now - started)));
    };
    next();
  }

  // -- the contract for tests and tools -----------------------------------------------------
  window.evaConsole = {
    worldToClient(x, y) {
      const p = worldToCanvas(x, y);
      if (!p) return null;
      const rect = canvas.getBoundingClientRect();
      return { x: rect.left + p.x, y: rect.top + p.y };
    },
    clientToWorld(x, y) {
      const rect = canvas.getBoundingClientRect();
      return canvasToWorld(x - rect.left, y - rect.top);
    },
    robotPose() { return s.pose ? [s.pose.x, s.pose.y, s.pose.yaw] : null; },
    ready() { return Boolean(s.world && s.mapImage); },
    state() { return s; },
    // [pose t as sent, wall ms (epoch) of the frame that drew it], the last 2000 poses
    drawLog() { return drawLog.slice(); },
    // what the last frame drew: {plan: points of the planned path, checkpoints: {state: n}}
    drawn() { return JSON.parse(JSON.stringify(drawn)); },
  };

  connect();
  cameraLoop("rgb", $("camera"), "rgb-fps");
  cameraLoop("ir", $("camera-ir"), "ir-fps");
})();
