// svelte-check and the Vite plugin read this; TypeScript in <script lang="ts"> needs no
// preprocessor in Svelte 5 (types are stripped by the compiler).
export default {
  compilerOptions: {
    runes: true,
  },
};
