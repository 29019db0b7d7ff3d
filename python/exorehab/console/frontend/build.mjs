// Bundles the console's live pages for the browser:
//   src/live.ts         -> ../static/dist/live.js (+ live.css: uPlot's styles)
//   src/patient_view.ts -> ../static/dist/patient_view.js
// ES modules, minified, with source maps, for es2020 browsers.
// Run after `npm ci`:  node build.mjs   (the Makefile's install step does both).
import * as esbuild from 'esbuild';
import { fileURLToPath } from 'node:url';
import path from 'node:path';

const here = path.dirname(fileURLToPath(import.meta.url));

const result = await esbuild.build({
  absWorkingDir: here,
  entryPoints: { live: 'src/live.ts', patient_view: 'src/patient_view.ts' },
  outdir: path.join(here, '..', 'static', 'dist'),
  bundle: true,
  format: 'esm',
  platform: 'browser',
  target: 'es2020',
  minify: true,
  sourcemap: true,
  legalComments: 'linked',
  metafile: true,
  logLevel: 'warning',
});

const outputs = Object.entries(result.metafile.outputs)
  .filter(([file]) => !file.endsWith('.map') && !file.endsWith('.LEGAL.txt'))
  .map(([file, info]) => `${path.relative(here, path.join(here, file))} ${(info.bytes / 1024).toFixed(0)} KiB`);
console.log(`esbuild ${esbuild.version}: ${outputs.join(', ')}`);
