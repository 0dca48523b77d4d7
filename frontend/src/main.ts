import { mount } from 'svelte';
import './app.css';
import AppShell from './App.svelte';
import { App } from './lib/stores/app.svelte';

const target = document.getElementById('app');
if (!target) throw new Error('canwatch: #app missing from index.html');

const app = new App();
mount(AppShell, { target, props: { app } });
