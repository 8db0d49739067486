// Validates GLB files with the Khronos glTF validator.
// Usage: node validate_gltf.js FILE.glb...   (module dir from $GLTF_VALIDATOR_DIR,
// default /tmp/gltfv/node_modules/gltf-validator). Exit code 1 if any file has errors.
const fs = require('fs');
const dir = process.env.GLTF_VALIDATOR_DIR || '/tmp/gltfv/node_modules/gltf-validator';
const validator = require(dir);

(async () => {
  let failed = 0;
  for (const f of process.argv.slice(2)) {
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(f)));
    const issues = report.issues;
    console.log(`${f}: ${issues.numErrors} errors, ${issues.numWarnings} warnings`);
    for (const m of issues.messages.filter((m) => m.severity <= 1).slice(0, 20)) {
      console.log(`  [${m.severity === 0 ? 'error' : 'warning'}] ${m.code} ${m.pointer || ''} ${m.message}`);
    }
    if (issues.numErrors > 0) failed++;
  }
  process.exit(failed ? 1 : 0);
})().catch((e) => {
  console.error(e);
  process.exit(2);
});
