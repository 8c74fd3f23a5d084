#!/usr/bin/env node
// Runs the Khronos glTF validator on each GLB named on the command line and prints one summary
// line per file (errors, warnings, infos, hints) followed by its messages, at most five per issue
// code. Exit status: 0 when no file has an error, 1 when one has, 2 on bad usage or a file the
// validator cannot read.
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

async function main(files) {
  if (files.length === 0) {
    console.error('usage: validate.js FILE.glb...');
    return 2;
  }
  let failed = 0;
  for (const file of files) {
    let report;
    try {
      report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)),
                                             {uri: path.basename(file), maxIssues: 0});
    } catch (e) {
      console.error(`${file}: the validator could not read it: ${e}`);
      return 2;
    }
    const i = report.issues;
    console.log(`${file}: ${i.numErrors} errors, ${i.numWarnings} warnings, ${i.numInfos} infos, ` +
                `${i.numHints} hints`);
    const shown = new Map();
    for (const m of i.messages) {
      const n = shown.get(m.code) || 0;
      shown.set(m.code, n + 1);
      if (n < 5) {
        const level = ['error', 'warning', 'info', 'hint'][m.severity] || m.severity;
        console.log(`  ${level} ${m.code} ${m.pointer || ''}: ${m.message}`);
      } else if (n === 5) {
        console.log(`  ... more ${m.code}`);
      }
    }
    if (i.numErrors > 0) failed += 1;
  }
  return failed > 0 ? 1 : 0;
}

main(process.argv.slice(2)).then((code) => process.exit(code));
