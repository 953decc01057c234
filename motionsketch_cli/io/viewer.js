// The viewer's page script (io/viewer.py): draws the result held in the page's JSON element
// "data" with Plotly (inlined before this script). No network access: the page's CSP
// forbids it. With #selftest in the URL it drives its own sliders and writes what it saw
// into the element "selftest" (the browser test reads it with Chromium's --dump-dom).
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("data").textContent);
  const seen = {errors: [], violations: []};
  window.addEventListener("error", (e) => seen.errors.push(String(e.message)));
  document.addEventListener("securitypolicyviolation", (e) => seen.violations.push(e.blockedURI));
  const config = {displaylogo: false, responsive: true, modeBarButtonsToRemove: ["toImage"]};
  const column = (rows, j) => rows.map((r) => r[j]);

  // ---- the robot in 3-D: its collision spheres along the delivered path --------------------
  const ICO = (() => {  // an icosahedron of unit radius
    const p = (1 + Math.sqrt(5)) / 2, n = Math.sqrt(1 + p * p);
    const v = [[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p],
               [0, -1, -p], [0, 1, -p], [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]]
      .map((a) => a.map((c) => c / n));
    const f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
               [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
               [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
               [8, 6, 7], [9, 8, 1]];
    return {v, f};
  })();

  function spheres(centres, radii) {
    const x = [], y = [], z = [], i = [], j = [], k = [];
    centres.forEach((c, b) => {
      const base = x.length;
      ICO.v.forEach((v) => {
        x.push(c[0] + radii[b] * v[0]); y.push(c[1] + radii[b] * v[1]);
        z.push(c[2] + radii[b] * v[2]);
      });
      ICO.f.forEach((f) => { i.push(base + f[0]); j.push(base + f[1]); k.push(base + f[2]); });
    });
    return {x, y, z, i, j, k};
  }

  function links(joints, parents) {  // each joint to its parent (the world's origin: -1)
    const x = [], y = [], z = [];
    joints.forEach((p, j) => {
      const q = parents[j] < 0 ? [0, 0, 0] : joints[parents[j]];
      x.push(q[0], p[0], null); y.push(q[1], p[1], null); z.push(q[2], p[2], null);
    });
    return {x, y, z};
  }

  function robot() {
    const R = D.robot;
    if (!R) return null;
    const gd = document.getElementById("robot");
    const traces = [];
    const moving = [];  // (trace index, pose -> {x, y, z})
    if (R.skeleton) {
      const pose = (k) => links(R.skeleton.joints[k], R.skeleton.parents);
      moving.push([traces.length, pose]);
      traces.push(Object.assign({type: "scatter3d", mode: "lines+markers", name: "joints",
        line: {color: "#222", width: 8}, marker: {size: 4, color: "#f58518"},
        hoverinfo: "skip"}, pose(0)));
    }
    if (R.meshes) {  // the robot's visual meshes, each placed by its (R | t) at the pose
      const faces = {i: [], j: [], k: []};
      let base = 0;
      R.meshes.shapes.forEach((m) => {
        m.faces.forEach((f) => {
          faces.i.push(base + f[0]); faces.j.push(base + f[1]); faces.k.push(base + f[2]);
        });
        base += m.vertices.length;
      });
      const pose = (k) => {
        const x = [], y = [], z = [];
        R.meshes.shapes.forEach((m, g) => {
          const P = R.meshes.placements[k][g];
          m.vertices.forEach((v) => {
            x.push(P[0] * v[0] + P[1] * v[1] + P[2] * v[2] + P[3]);
            y.push(P[4] * v[0] + P[5] * v[1] + P[6] * v[2] + P[7]);
            z.push(P[8] * v[0] + P[9] * v[1] + P[10] * v[2] + P[11]);
          });
        });
        return {x, y, z};
      };
      moving.push([traces.length, pose]);
      traces.push(Object.assign({type: "mesh3d", name: "robot", color: "#d8d8d8",
        flatshading: true, lighting: {ambient: 0.5, diffuse: 0.8}, hoverinfo: "skip"},
        faces, pose(0)));
    }
    if (R.body) {
      const pose = (k) => spheres(R.body.centres[k], R.body.radii);
      moving.push([traces.length, pose]);
      traces.push(Object.assign({type: "mesh3d", name: "collision spheres", color: "#4c78a8",
                                 opacity: 0.5, flatshading: true, hoverinfo: "skip"}, pose(0)));
    }
    D.world.forEach((w) => traces.push({type: "scatter3d", mode: "lines", name: w.label,
      x: column(w.points, 0), y: column(w.points, 1), z: column(w.points, 2),
      line: {color: "#999", width: 2}, hoverinfo: "name"}));
    Object.entries(R.frames).forEach(([name, paths]) => {
      Object.entries(paths).forEach(([which, xyz]) => traces.push({type: "scatter3d",
        mode: "lines", name: `${name} ${which}`, x: column(xyz, 0), y: column(xyz, 1),
        z: column(xyz, 2), line: {width: which === "planned" ? 5 : 3}}));
    });
    R.tasks.forEach((t) => traces.push(Object.assign({type: "mesh3d", name: t.label,
      opacity: 0.25, color: "#e45756", hoverinfo: "name"}, t.mesh)));
    const layout = {title: {text: `${D.name}: the robot along the delivered path`},
                    scene: {aspectmode: "data"}, margin: {l: 0, r: 0, b: 0, t: 40},
                    showlegend: true, height: 560};
    Plotly.newPlot(gd, traces, layout, config);
    const slider = document.getElementById("time");
    const label = document.getElementById("time-label");
    slider.max = R.times.length - 1;
    const show = (index) => {
      label.textContent = `t = ${R.times[index].toFixed(3)}`;
      moving.forEach(([trace, pose]) => {
        const m = pose(index);
        Plotly.restyle(gd, {x: [m.x], y: [m.y], z: [m.z]}, [trace]);
      });
    };
    slider.addEventListener("input", () => show(Number(slider.value)));
    let timer = null;
    document.getElementById("play").addEventListener("click", (e) => {
      if (timer) { clearInterval(timer); timer = null; e.target.textContent = "play"; return; }
      e.target.textContent = "pause";
      timer = setInterval(() => {
        slider.value = (Number(slider.value) + 1) % (R.times.length);
        show(Number(slider.value));
      }, 60);
    });
    show(0);
    return gd;
  }

  // ---- the flow: the sketch deforming into the plan, on an s slider ------------------------
  function flow() {
    const gd = document.getElementById("flow");
    const pick = document.getElementById("pair");
    D.pairs.forEach(([a, b], n) => {
      const o = document.createElement("option");
      o.value = n; o.textContent = `${D.state[a]} – ${D.state[b]}`;  // text, not markup
      pick.appendChild(o);
    });
    const slider = document.getElementById("s");
    const label = document.getElementById("s-label");
    slider.max = D.flow.s.length - 1;
    const draw = () => {
      const [a, b] = D.pairs[Number(pick.value)];
      const k = Number(slider.value);
      const traces = [
        {x: column(D.flow.v[k], a), y: column(D.flow.v[k], b), name: "the flow's curve at s",
         line: {color: "#888", dash: "dash"}},
        {x: column(D.planned, a), y: column(D.planned, b), name: "planned", line: {width: 3}},
        {x: column(D.followed, a), y: column(D.followed, b), name: "followed, GHF controls",
         line: {dash: "dashdot"}}];
      if (D.corrected) traces.push({x: column(D.corrected, a), y: column(D.corrected, b),
        name: "followed, landed controls (delivered)", line: {dash: "dot", width: 3}});
      (D.outlines[`${a},${b}`] || []).forEach((o) => traces.push({x: column(o.points, 0),
        y: column(o.points, 1), name: o.label, fill: "toself", line: {color: "#999"},
        showlegend: false}));
      label.textContent = `s = ${D.flow.s[k].toPrecision(3)}`;
      Plotly.react(gd, traces, {title: {text: `${D.name}: the sketch deformed by the flow`},
        xaxis: {title: {text: D.state_text[a]}}, yaxis: {title: {text: D.state_text[b]},
        scaleanchor: "x"}, height: 520, margin: {t: 40}}, config);
    };
    pick.addEventListener("change", draw);
    slider.addEventListener("input", draw);
    draw();
    return gd;
  }

  // ---- controls and errors over t --------------------------------------------------------
  function series() {
    const traces = [];
    D.controls.names.forEach((name, j) => traces.push({x: D.t, y: column(D.controls.u, j),
      name: `u ${name}`, xaxis: "x", yaxis: "y"}));
    D.errors.forEach((e) => traces.push({x: D.t, y: e.values, name: e.label, xaxis: "x2",
      yaxis: "y2"}));
    Plotly.newPlot("series", traces, {title: {text: "controls and errors over t"},
      grid: {rows: 2, columns: 1, pattern: "independent"}, height: 620,
      yaxis: {title: {text: "controls"}},
      yaxis2: {title: {text: "|followed − planned|"}, type: "log"},
      xaxis2: {title: {text: "t"}}, margin: {t: 40}}, config);
  }

  const robotPlot = robot();
  const flowPlot = flow();
  series();
  if (location.hash === "#selftest") {  // drive the sliders; say what was drawn
    const report = {errors: seen.errors, violations: seen.violations, robot: null, flow: null};
    if (robotPlot && (D.robot.skeleton || D.robot.body)) {  // the last joint's drawn place
      const at = () => ["x", "y", "z"].map((c) => robotPlot.data[0][c].slice());
      const before = at();
      const slider = document.getElementById("time");
      slider.value = slider.max;
      slider.dispatchEvent(new Event("input"));
      const after = at();
      let moved = 0;  // the largest change of a drawn point's coordinate
      before.forEach((xs, c) => xs.forEach((v, i) => {
        if (v !== null) moved = Math.max(moved, Math.abs(after[c][i] - v));
      }));
      report.robot = {moved, points: before[0].length, frames: D.robot.times.length,
                      last: after.map((xs) => xs[xs.length - 2])};
    }
    const s = document.getElementById("s");
    const first = flowPlot.data[0].y.slice();
    s.value = s.max;
    s.dispatchEvent(new Event("input"));
    report.flow = {changed: flowPlot.data[0].y.some((v, i) => v !== first[i]),
                   snapshots: D.flow.s.length};
    report.plots = document.querySelectorAll(".js-plotly-plot").length;
    document.getElementById("selftest").textContent = JSON.stringify(report);
  }
})();
