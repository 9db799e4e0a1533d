// The top-down map: grid, the planner's map, trail, body, feet, support polygon, obstacles, paths, the prediction's ghost.
"use strict";

const RagnoMap = (() => {
  const BODY = [[0.14, 0.0], [0.09, 0.07], [-0.11, 0.07], [-0.11, -0.07], [0.09, -0.07]];

  class MapView {
    constructor(canvas) {
      this.canvas = canvas;
      this.ctx = canvas.getContext("2d");
      this.scale = 250; // pixels per metre
      this.center = [0, 0];
      canvas.addEventListener("wheel", (e) => {
        e.preventDefault();
        this.scale = Math.min(2000, Math.max(20, this.scale * (e.deltaY < 0 ? 1.2 : 1 / 1.2)));
      }, { passive: false });
    }

    toPx(x, y) {
      const c = this.canvas;
      return [c.width / 2 + (x - this.center[0]) * this.scale,
              c.height / 2 - (y - this.center[1]) * this.scale];
    }

    toWorld(px, py) {
      const c = this.canvas, r = c.getBoundingClientRect();
      const sx = c.width / r.width, sy = c.height / r.height;
      const cx = (px - r.left) * sx, cy = (py - r.top) * sy;
      return [this.center[0] + (cx - c.width / 2) / this.scale,
              this.center[1] - (cy - c.height / 2) / this.scale];
    }

    line(pts, color, width, close, dash) {
      if (!pts || pts.length < 2) return;
      const g = this.ctx;
      g.beginPath();
      pts.forEach((p, i) => { const q = this.toPx(p[0], p[1]); i ? g.lineTo(q[0], q[1]) : g.moveTo(q[0], q[1]); });
      if (close) g.closePath();
      g.setLineDash(dash || []);
      g.strokeStyle = color; g.lineWidth = width; g.stroke();
      g.setLineDash([]);
    }

    fill(pts, color) {
      if (!pts || pts.length < 3) return;
      const g = this.ctx;
      g.beginPath();
      pts.forEach((p, i) => { const q = this.toPx(p[0], p[1]); i ? g.lineTo(q[0], q[1]) : g.moveTo(q[0], q[1]); });
      g.closePath(); g.fillStyle = color; g.fill();
    }

    dot(x, y, r, color, filled) {
      const g = this.ctx, q = this.toPx(x, y);
      g.beginPath(); g.arc(q[0], q[1], r, 0, 2 * Math.PI);
      if (filled) { g.fillStyle = color; g.fill(); } else { g.strokeStyle = color; g.lineWidth = 1.5; g.stroke(); }
    }

    body(x, y, yaw, color, fillColor) {
      const c = Math.cos(yaw), s = Math.sin(yaw);
      const pts = BODY.map(([bx, by]) => [x + c * bx - s * by, y + s * bx + c * by]);
      if (fillColor) this.fill(pts, fillColor);
      this.line(pts, color, 2, true);
      this.line([[x, y], [x + c * 0.14, y + s * 0.14]], color, 2);
    }

    grid() {
      const g = this.ctx, c = this.canvas;
      const step = this.scale > 400 ? 0.1 : this.scale > 80 ? 0.5 : 1.0;
      const x0 = this.center[0] - c.width / 2 / this.scale, x1 = this.center[0] + c.width / 2 / this.scale;
      const y0 = this.center[1] - c.height / 2 / this.scale, y1 = this.center[1] + c.height / 2 / this.scale;
      g.strokeStyle = "#262a31"; g.lineWidth = 1;
      for (let x = Math.floor(x0 / step) * step; x <= x1; x += step) this.line([[x, y0], [x, y1]], "#262a31", 1);
      for (let y = Math.floor(y0 / step) * step; y <= y1; y += step) this.line([[x0, y], [x1, y]], "#262a31", 1);
      this.line([[0, y0], [0, y1]], "#39404a", 1);
      this.line([[x0, 0], [x1, 0]], "#39404a", 1);
      g.fillStyle = "#777"; g.font = "11px sans-serif";
      g.fillText(`grid ${step} m`, 6, c.height - 6);
    }

    draw(state, ghost, waypoints) {
      const g = this.ctx, c = this.canvas;
      g.clearRect(0, 0, c.width, c.height);
      const pose = state && state.pose;
      if (pose) this.center = [pose.x, pose.y];
      this.grid();
      if (!state) return;
      if (state.map) {
        const h = state.map.cell / 2;
        state.map.cells.forEach(([x, y, low]) => {
          this.fill([[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]],
            low ? "rgba(230,200,40,0.5)" : "rgba(220,60,50,0.6)");
        });
      }
      (state.world_obstacles || []).forEach((poly) => {
        this.fill(poly, "rgba(255,85,85,0.35)");
        this.line(poly, "#f55", 1.5, true);
      });
      this.line(state.trail, "#5af", 1.5);
      (state.obstacles || []).forEach(([x, y, w]) => {
        this.dot(x, y, Math.max(3, (w / 2) * this.scale), "#f55", false);
      });
      if (state.path && state.path.length) this.line(state.path, "#fd5", 2, false, [6, 4]);
      if (waypoints && waypoints.length) {
        const from = pose ? [[pose.x, pose.y]] : [];
        this.line(from.concat(waypoints), "#fd5", 1, false, [2, 3]);
        waypoints.forEach(([x, y]) => this.dot(x, y, 4, "#fd5", true));
      }
      if (ghost) {
        this.line(ghost.trail, "#c8f", 1.5, false, [4, 3]);
        const e = ghost.end;
        this.body(e[0], e[1], e[2], "#c8f", "rgba(200,136,255,0.18)");
        ghost.feet.forEach(([x, y]) => this.dot(x, y, 3, "#c8f", false));
      }
      if (state.support && state.support.length >= 3) {
        this.fill(state.support, "rgba(68,170,136,0.25)");
        this.line(state.support, "#4a8", 1.5, true);
      }
      if (pose) this.body(pose.x, pose.y, pose.yaw, pose.stale ? "#888" : "#eee", null);
      (state.feet || []).forEach(([x, y, down]) => this.dot(x, y, 3.5, down ? "#4a8" : "#e94", down));
    }
  }
  return { MapView };
})();
