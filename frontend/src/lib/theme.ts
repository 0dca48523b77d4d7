/** Dark by default (a dim pit corner, a phone at night); light when asked or preferred. */
export type Theme = 'dark' | 'light';

export const THEME_KEY = 'canwatch.theme';
export const SOUND_KEY = 'canwatch.sound';

/** A stored choice wins; on a first visit follow prefers-color-scheme; else dark. */
export function initialTheme(stored: string | null, prefersLight: boolean): Theme {
  if (stored === 'light' || stored === 'dark') return stored;
  return prefersLight ? 'light' : 'dark';
}
