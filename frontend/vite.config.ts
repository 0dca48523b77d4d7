/// <reference types="vitest/config" />
import { fileURLToPath } from 'node:url';
import { defineConfig } from 'vite';
import { svelte } from '@sveltejs/vite-plugin-svelte';
import { svelteTesting } from '@testing-library/svelte/vite';

// The spec tables live in the repo's shared/ folder (read by the backend too) and are
// imported from there, never copied: let Vite read one level above frontend/.
const repoRoot = fileURLToPath(new URL('..', import.meta.url));

// The backend (FastAPI) listens here during development; `npm run dev` proxies to it.
const backend = process.env.CANWATCH_BACKEND ?? 'http://127.0.0.1:8080';

export default defineConfig({
  base: '/',
  plugins: [svelte(), svelteTesting()],
  server: {
    fs: { allow: [repoRoot] },
    proxy: {
      '/api': { target: backend, changeOrigin: false },
      '/ws': { target: backend, ws: true, changeOrigin: false },
    },
  },
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    // The pit laptop serves these from localhost: no CDN, no preloads of remote assets.
    assetsInlineLimit: 4096,
    target: 'es2022',
    reportCompressedSize: true,
  },
  test: {
    environment: 'jsdom',
    include: ['src/**/*.test.ts'],
    setupFiles: ['src/test-setup.ts'],
    restoreMocks: true,
    reporters: ['default', './src/test/summary-reporter.ts'],
  },
});
