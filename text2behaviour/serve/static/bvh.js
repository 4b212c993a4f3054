// BVH text -> joints + motion rows, and forward kinematics (no three.js needed).
// A joint's local translation is its OFFSET plus its position channels (the usual reading;
// t2b writes joints that have position channels with OFFSET 0 0 0, so every reader agrees).

export function parseBVH(text) {
  const lines = text.split(/\r?\n/);
  const joints = [];
  const stack = [];
  let i = 0;
  for (; i < lines.length; i++) {
    const t = lines[i].trim().split(/\s+/);
    const kw = t[0];
    if (kw === 'ROOT' || kw === 'JOINT') {
      joints.push({ name: t.slice(1).join(' '), parent: stack.length ? stack[stack.length - 1] : -1,
        offset: [0, 0, 0], channels: [], end: false });
    } else if (kw === 'End') {
      const p = stack[stack.length - 1];
      joints.push({ name: joints[p].name + '_End', parent: p, offset: [0, 0, 0], channels: [], end: true });
    } else if (kw === '{') {
      stack.push(joints.length - 1);
    } else if (kw === '}') {
      stack.pop();
    } else if (kw === 'OFFSET') {
      joints[joints.length - 1].offset = t.slice(1, 4).map(Number);
    } else if (kw === 'CHANNELS') {
      joints[joints.length - 1].channels = t.slice(2);
    } else if (kw === 'MOTION') {
      break;
    }
  }
  if (!joints.length) throw new Error('not a BVH file: no ROOT joint');
  let col = 0;
  for (const j of joints) { j.col = col; col += j.channels.length; }
  const bvh = { joints, nChannels: col, frameTime: 1 / 20, rows: [] };
  for (i++; i < lines.length; i++) {
    const line = lines[i].trim();
    if (!line) continue;
    if (line.startsWith('Frames:')) continue;
    if (line.startsWith('Frame Time:')) { bvh.frameTime = Number(line.split(':')[1]); continue; }
    const row = line.split(/\s+/).map(Number);
    if (row.length !== col) throw new Error(`BVH frame ${bvh.rows.length + 1} has ${row.length} values, expected ${col}`);
    bvh.rows.push(row);
  }
  return bvh;
}

function axisMatrix(axis, deg) {
  const a = deg * Math.PI / 180, c = Math.cos(a), s = Math.sin(a);
  if (axis === 'X') return [1, 0, 0, 0, c, -s, 0, s, c];
  if (axis === 'Y') return [c, 0, s, 0, 1, 0, -s, 0, c];
  return [c, -s, 0, s, c, 0, 0, 0, 1];
}

function mul(a, b) {
  const o = new Array(9);
  for (let r = 0; r < 3; r++) for (let c = 0; c < 3; c++) {
    o[r * 3 + c] = a[r * 3] * b[c] + a[r * 3 + 1] * b[3 + c] + a[r * 3 + 2] * b[6 + c];
  }
  return o;
}

// (J * 3) world positions of every joint (End Sites included) for one motion row.
export function positions(bvh, row) {
  const J = bvh.joints.length;
  const pos = new Float64Array(J * 3);
  const rot = new Array(J);
  bvh.joints.forEach((j, k) => {
    let R = [1, 0, 0, 0, 1, 0, 0, 0, 1];
    const t = j.offset.slice();
    j.channels.forEach((ch, c) => {
      const v = row ? row[j.col + c] : 0;
      const axis = ch[0].toUpperCase();
      if (ch.endsWith('rotation')) R = mul(R, axisMatrix(axis, v));
      else t['XYZ'.indexOf(axis)] += v;
    });
    if (j.parent < 0) {
      rot[k] = R;
      pos.set(t, k * 3);
    } else {
      const P = rot[j.parent];
      rot[k] = mul(P, R);
      for (let r = 0; r < 3; r++) {
        pos[k * 3 + r] = pos[j.parent * 3 + r] + P[r * 3] * t[0] + P[r * 3 + 1] * t[1] + P[r * 3 + 2] * t[2];
      }
    }
  });
  return pos;
}
