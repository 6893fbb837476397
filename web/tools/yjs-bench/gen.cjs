#!/usr/bin/env node
// Writes the Yjs updates the live benchmark (crates/ekonte/benches/live.rs) sends through
// y-websocket: for each of N clients, M successive updates of one shared document (a Y.Map
// entry per client, `map.set("c<i>", "~<i>:<seq>~" + padding)`), each already framed as the
// y-protocol message a y-websocket client sends (messageSync = 0, messageYjsUpdate = 2, the
// update as var-length bytes). One line per update: `<client> <seq> <base64 message>`.
//
// Usage: node gen.cjs CLIENTS UPDATES_PER_CLIENT VALUE_BYTES > updates.txt
const Y = require('yjs')
const encoding = require('lib0/encoding')

const [clients, updates, size] = process.argv.slice(2).map(Number)
if (!(clients > 0 && updates > 0 && size >= 16)) {
  console.error('usage: node gen.cjs CLIENTS UPDATES_PER_CLIENT VALUE_BYTES (>= 16)')
  process.exit(2)
}
const out = []
for (let i = 0; i < clients; i++) {
  const doc = new Y.Doc()
  doc.clientID = i + 1
  const map = doc.getMap('m')
  let last = null
  doc.on('update', (u) => { last = u })
  for (let seq = 0; seq < updates; seq++) {
    const marker = `~${i}:${seq}~`
    map.set(`c${i}`, marker + 'x'.repeat(Math.max(0, size - marker.length)))
    const enc = encoding.createEncoder()
    encoding.writeVarUint(enc, 0) // messageSync
    encoding.writeVarUint(enc, 2) // messageYjsUpdate
    encoding.writeVarUint8Array(enc, last)
    out.push(`${i} ${seq} ${Buffer.from(encoding.toUint8Array(enc)).toString('base64')}`)
    if (out.length >= 10000) {
      process.stdout.write(out.join('\n') + '\n')
      out.length = 0
    }
  }
}
process.stdout.write(out.join('\n') + (out.length ? '\n' : ''))
