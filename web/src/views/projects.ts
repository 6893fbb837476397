// Projects: the list, and a project's page with its storyboards, members and roles, characters
// and statuses.

import { all, api, describe } from "../api";
import { h, clear, toast } from "../dom";
import type { App } from "../main";
import { describeBuild, type Character, type Member, type Project, type Role, type Status, type Storyboard } from "../model";

function inlineForm(placeholder: string, button: string, onSubmit: (value: string) => Promise<void>, name: string): HTMLFormElement {
  const input = h("input", { name, placeholder, required: true, "aria-label": placeholder });
  const f = h("form", { class: "inline" }, input, h("button", { type: "submit", class: "primary" }, button));
  f.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    try {
      await onSubmit(input.value.trim());
      input.value = "";
    } catch (e) {
      toast(describe(e), "error");
    }
  });
  return f;
}

export async function projectList(app: App, main: HTMLElement): Promise<() => void> {
  const list = h("ul", { class: "cards projects" });
  const render = async () => {
    const projects = await all<Project>("/projects");
    clear(list);
    if (!projects.length) list.append(h("li", { class: "hint" }, "No projects yet: create one to start a storyboard."));
    for (const p of projects)
      list.append(
        h("li", {}, h("a", { href: `/projects/${p.id}`, "data-nav": true, class: "card-link" }, h("strong", {}, p.name), h("span", { class: "muted" }, `${p.fps} fps · ${p.role}`))),
      );
  };
  main.append(
    h("section", { class: "page" },
      h("h1", {}, "Projects"),
      inlineForm("New project name", "Create project", async (name) => {
        const p = await api<Project>("POST", "/projects", { name });
        app.go(`/projects/${p.id}`);
      }, "project-name"),
      list,
    ),
  );
  await render();
  return () => undefined;
}

export async function projectPage(app: App, main: HTMLElement, id: string): Promise<() => void> {
  const project = await api<Project>("GET", `/projects/${id}`);
  app.setCrumbs(project.name);
  const owner = project.role === "owner";
  const canEdit = project.role !== "viewer";

  const boards = h("ul", { class: "cards storyboards" });
  const renderBoards = async () => {
    const items = await all<Storyboard>(`/projects/${id}/storyboards`);
    clear(boards);
    if (!items.length) boards.append(h("li", { class: "hint" }, "No storyboards yet."));
    for (const sb of items) {
      const title = h("a", { href: `/storyboards/${sb.id}`, "data-nav": true, class: "card-link" }, h("strong", {}, sb.title), h("span", { class: "muted" }, `revision ${sb.revision}`));
      const actions = canEdit
        ? h("span", { class: "actions" },
            h("button", { class: "link", onclick: async () => {
              const t = prompt("Rename storyboard", sb.title);
              if (!t) return;
              try { await api("PATCH", `/storyboards/${sb.id}`, { title: t }); await renderBoards(); } catch (e) { toast(describe(e), "error"); }
            } }, "Rename"),
            h("button", { class: "link danger", onclick: async () => {
              if (!confirm(`Delete the storyboard “${sb.title}” and all its panels?`)) return;
              try { await api("DELETE", `/storyboards/${sb.id}`); await renderBoards(); } catch (e) { toast(describe(e), "error"); }
            } }, "Delete"))
        : null;
      boards.append(h("li", {}, title, actions));
    }
  };

  const members = h("table", { class: "members" });
  const renderMembers = async () => {
    const items = await all<Member>(`/projects/${id}/members`);
    clear(members);
    members.append(h("tr", {}, h("th", {}, "Name"), h("th", {}, "E-mail"), h("th", {}, "Role"), h("th", {})));
    for (const m of items) {
      const role = h("select", { "aria-label": `Role of ${m.name}`, disabled: !owner },
        ...(["owner", "editor", "viewer"] as Role[]).map((r) => h("option", { value: r, selected: r === m.role }, r)));
      role.addEventListener("change", async () => {
        try { await api("PATCH", `/projects/${id}/members/${m.user_id}`, { role: role.value }); toast(`${m.name} is now ${role.value}`); }
        catch (e) { toast(describe(e), "error"); role.value = m.role; }
      });
      const remove = owner || m.user_id === app.user.id
        ? h("button", { class: "link danger", onclick: async () => {
            if (!confirm(m.user_id === app.user.id ? "Leave this project?" : `Remove ${m.name} from the project?`)) return;
            try { await api("DELETE", `/projects/${id}/members/${m.user_id}`); if (m.user_id === app.user.id) app.go("/"); else await renderMembers(); }
            catch (e) { toast(describe(e), "error"); }
          } }, m.user_id === app.user.id ? "Leave" : "Remove")
        : null;
      members.append(h("tr", {}, h("td", {}, m.name), h("td", {}, m.email), h("td", {}, role), h("td", {}, remove)));
    }
  };
  const addMember = h("form", { class: "inline" },
    h("input", { name: "email", type: "email", placeholder: "E-mail of an existing account", required: true, "aria-label": "Member e-mail" }),
    h("select", { name: "role", "aria-label": "Role" }, h("option", { value: "editor" }, "editor"), h("option", { value: "viewer" }, "viewer"), h("option", { value: "owner" }, "owner")),
    h("button", { type: "submit", class: "primary" }, "Add member"));
  addMember.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const d = new FormData(addMember);
    try { await api("POST", `/projects/${id}/members`, { email: d.get("email"), role: d.get("role") }); addMember.reset(); await renderMembers(); }
    catch (e) { toast(describe(e), "error"); }
  });

  const characters = h("ul", { class: "chips" });
  const renderCharacters = async () => {
    const items = await all<Character>(`/projects/${id}/characters`);
    clear(characters);
    for (const c of items)
      characters.append(h("li", { style: { borderColor: c.color }, title: `Figures read at ${c.proportions.height_m.toFixed(2)} m, on: ${describeBuild(c.proportions)}` }, h("span", { class: "swatch", style: { background: c.color } }), c.name));
  };
  const addCharacter = h("form", { class: "inline" },
    h("input", { name: "name", placeholder: "Character name", required: true, "aria-label": "Character name" }),
    h("input", { name: "color", type: "color", value: "#e4572e", "aria-label": "Character colour" }),
    h("button", { type: "submit", class: "primary" }, "Add character"));
  addCharacter.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const d = new FormData(addCharacter);
    try { await api("POST", `/projects/${id}/characters`, { name: d.get("name"), color: d.get("color") }); addCharacter.reset(); await renderCharacters(); }
    catch (e) { toast(describe(e), "error"); }
  });

  const statuses = h("table", { class: "statuses" });
  const renderStatuses = async () => {
    const items = (await api<{ items: Status[] }>("GET", `/projects/${id}/statuses`)).items;
    clear(statuses);
    statuses.append(h("tr", {}, h("th", {}, "Colour"), h("th", {}, "Name"), h("th", {}, "Order"), h("th", {}, "Flags"), h("th", {})));
    for (const s of items) {
      const color = h("input", { type: "color", value: s.color, disabled: !owner, "aria-label": `Colour of ${s.name}` });
      const name = h("input", { value: s.name, disabled: !owner, "aria-label": `Name of ${s.name}` });
      const order = h("input", { type: "number", value: s.sort_order, disabled: !owner, style: { width: "4em" }, "aria-label": `Order of ${s.name}` });
      const flagNames = ["default", "wip", "feedback", "retake", "done"] as const;
      const flagBoxes = flagNames.map((f) =>
        h("input", { type: "checkbox", checked: (s as unknown as Record<string, boolean>)[`is_${f}`], disabled: !owner, "aria-label": `${s.name} is ${f}`, title: f }));
      const save = async () => {
        const flags = Object.fromEntries(flagNames.map((f, i) => [`is_${f}`, flagBoxes[i].checked]));
        try { await api("PATCH", `/statuses/${s.id}`, { name: name.value, color: color.value, sort_order: Number(order.value), flags }); }
        catch (e) { toast(describe(e), "error"); }
        await renderStatuses();
      };
      color.addEventListener("change", save);
      name.addEventListener("change", save);
      order.addEventListener("change", save);
      for (const b of flagBoxes) b.addEventListener("change", save);
      const flags = h("span", { class: "flags" }, ...flagNames.map((f, i) => h("label", { class: "check" }, flagBoxes[i], f)));
      const remove = owner
        ? h("button", { class: "link danger", onclick: async () => {
            if (!confirm(`Delete the status “${s.name}”?`)) return;
            try { await api("DELETE", `/statuses/${s.id}`); } catch (e) { toast(describe(e), "error"); }
            await renderStatuses();
          } }, "Delete")
        : null;
      statuses.append(h("tr", {}, h("td", {}, color), h("td", {}, name), h("td", {}, order), h("td", {}, flags), h("td", {}, remove)));
    }
  };

  const addStatus = h("form", { class: "inline" },
    h("input", { name: "status-name", placeholder: "New status name", required: true, "aria-label": "New status name" }),
    h("input", { name: "status-color", type: "color", value: "#7950f2", "aria-label": "New status colour" }),
    h("button", { type: "submit", class: "primary" }, "Add status"));
  addStatus.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const d = new FormData(addStatus);
    try { await api("POST", `/projects/${id}/statuses`, { name: d.get("status-name"), color: d.get("status-color") }); addStatus.reset(); await renderStatuses(); }
    catch (e) { toast(describe(e), "error"); }
  });

  main.append(
    h("section", { class: "page" },
      h("h1", {}, project.name),
      h("h2", {}, "Storyboards"),
      canEdit ? inlineForm("New storyboard title", "Create storyboard", async (title) => {
        const sb = await api<Storyboard>("POST", `/projects/${id}/storyboards`, { title });
        app.go(`/storyboards/${sb.id}`);
      }, "storyboard-title") : null,
      boards,
      h("h2", {}, "Characters"),
      h("p", { class: "muted" }, "Each character draws on its own layer, in its colour."),
      characters,
      canEdit ? addCharacter : null,
      h("h2", {}, "Members"),
      members,
      owner ? addMember : null,
      h("h2", {}, "Statuses"),
      owner ? null : h("p", { class: "muted" }, "Owners can rename, recolour, reorder and flag statuses."),
      statuses,
      owner ? addStatus : null,
    ),
  );
  await Promise.all([renderBoards(), renderMembers(), renderCharacters(), renderStatuses()]);
  return () => undefined;
}
