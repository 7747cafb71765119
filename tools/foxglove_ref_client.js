// A check by hand with the protocol's reference client (@foxglove/ws-protocol) under node >= 20.
//
// Not run by `make test` (it needs the npm package; install it outside the repository):
//   d=$(mktemp -d) && npm install --prefix "$d" --no-audit --no-fund @foxglove/ws-protocol@0.8.0
//   NODE_PATH="$d/node_modules" node --experimental-websocket tools/foxglove_ref_client.js \
//       ws://127.0.0.1:8765 foxglove.sdk.v1 /odom
// Prints JSON lines: serverInfo (with the negotiated subprotocol), the channel advertised for
// the topic, then its first message (CDR, base64) and exits 0. The client offers only the
// subprotocol given: foxglove.websocket.v1 (the client's SUPPORTED_SUBPROTOCOL) is refused by
// the SDK's server (HTTP 400, exit 3 on timeout); foxglove.sdk.v1 works.
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const [url, protocol, topic] = process.argv.slice(2);
const ws = new WebSocket(url, [protocol]);
const client = new FoxgloveClient({ ws });
const timer = setTimeout(() => { console.log(JSON.stringify({ event: 'timeout' })); process.exit(3); }, 10000);
client.on('error', (e) => { console.log(JSON.stringify({ event: 'error', message: String(e && e.message || e) })); });
client.on('close', (e) => { console.log(JSON.stringify({ event: 'close', code: e.code })); process.exit(2); });
client.on('serverInfo', (info) => console.log(JSON.stringify({ event: 'serverInfo', protocol: ws.protocol, info })));
const subs = new Map();
client.on('advertise', (channels) => {
  for (const ch of channels) {
    if (ch.topic === topic) {
      subs.set(client.subscribe(ch.id), ch);
      console.log(JSON.stringify({ event: 'advertise', topic: ch.topic, schemaName: ch.schemaName, schemaEncoding: ch.schemaEncoding, encoding: ch.encoding }));
    }
  }
});
client.on('message', ({ subscriptionId, timestamp, data }) => {
  const ch = subs.get(subscriptionId);
  const bytes = Buffer.from(data.buffer, data.byteOffset, data.byteLength);
  console.log(JSON.stringify({ event: 'message', topic: ch.topic, timestamp: timestamp.toString(), data: bytes.toString('base64') }));
  clearTimeout(timer); ws.close(); process.exit(0);
});
