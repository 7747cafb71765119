// A check by hand: the protocol's reference client (@foxglove/ws-protocol) drives the graph
// through foxglove_server as Foxglove's Teleop, Parameters and Service Call panels do.
//
// Not run by `make test` (it needs the npm package; install it outside the repository):
//   d=$(mktemp -d) && npm install --prefix "$d" --no-audit --no-fund @foxglove/ws-protocol@0.8.0
//   diffdrive_sim --ros-args -p cmd_vel_stamped:=false &   foxglove_server &
//   NODE_PATH="$d/node_modules" node --experimental-websocket tools/foxglove_ref_drive.js \
//       ws://127.0.0.1:8765
// Prints JSON lines: the capabilities; /diffdrive_sim's parameter count and max_wheel_speed;
// the values after setting it to 0.7 and after setting read-only wheel_radius (with the
// status the server sends); 20 plain Twist (0.3 m/s) published on /cmd_vel at 20 Hz; the
// answer to /diffdrive_sim/reset; then the close code the client saw. Exit 0, 3 on timeout.
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const [url] = process.argv.slice(2);
const ws = new WebSocket(url, ['foxglove.sdk.v1']);
const client = new FoxgloveClient({ ws });
const out = (event, more) => console.log(JSON.stringify({ event, ...more }));
const timer = setTimeout(() => { out('timeout'); process.exit(3); }, 30000);
const waiting = new Map();
const answer = (key) => new Promise((resolve) => waiting.set(key, resolve));
const settle = (key, value) => { const r = waiting.get(key); if (r) { waiting.delete(key); r(value); } };
const services = new Map();
client.on('serverInfo', (info) => settle('info', info));
client.on('parameterValues', ({ parameters, id }) => settle(id, parameters));
client.on('status', (status) => out('status', { message: status.message }));
client.on('advertiseServices', (list) => { for (const s of list) services.set(s.name, s); settle('services', null); });
client.on('serviceCallResponse', (r) => settle(`call${r.callId}`, Buffer.from(r.data.buffer, r.data.byteOffset, r.data.byteLength).toString('hex')));
client.on('serviceCallFailure', (r) => settle(`call${r.callId}`, `failure: ${r.message}`));
client.on('close', (e) => { out('close', { code: e.code, wasClean: e.wasClean }); clearTimeout(timer); process.exit(0); });
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

function twist(vx) {  // CDR (little endian): header, then linear xyz and angular xyz
  const bytes = new Uint8Array(4 + 48);
  bytes.set([0, 1, 0, 0]);
  new DataView(bytes.buffer).setFloat64(4, vx, true);
  return bytes;
}

(async () => {
  const info = await answer('info');
  out('serverInfo', { capabilities: info.capabilities });
  let p = answer('all'); client.getParameters([], 'all');
  const all = (await p).filter((x) => x.name.startsWith('/diffdrive_sim.'));
  out('parameters', { count: all.length, max_wheel_speed: all.find((x) => x.name === '/diffdrive_sim.max_wheel_speed') });
  p = answer('set'); client.setParameters([{ name: '/diffdrive_sim.max_wheel_speed', value: 0.7, type: 'float64' }], 'set');
  out('set', { values: await p });
  p = answer('ro'); client.setParameters([{ name: '/diffdrive_sim.wheel_radius', value: 1.0, type: 'float64' }], 'ro');
  out('set read-only', { values: await p });
  const cid = client.advertise({ topic: '/cmd_vel', encoding: 'cdr', schemaName: 'geometry_msgs/msg/Twist' });
  for (let k = 0; k < 20; k++) { client.sendMessage(cid, twist(0.3)); await sleep(50); }
  client.unadvertise(cid);
  out('published', { count: 20 });
  while (!services.has('/diffdrive_sim/reset')) await answer('services');
  p = answer('call1');
  client.sendServiceCallRequest({ serviceId: services.get('/diffdrive_sim/reset').id, callId: 1, encoding: 'cdr', data: new DataView(new Uint8Array([0, 1, 0, 0, 0]).buffer) });
  out('reset', { response: await p });
  ws.close(1000);
})();
