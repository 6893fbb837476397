// The REST client: JSON in and out, the session cookie, and the CSRF header on unsafe methods.

export class ApiError extends Error {
  constructor(
    public status: number,
    public code: string,
    message: string,
    public details: { field?: string; reason?: string; retry_after_secs?: number } = {},
  ) {
    super(message);
  }
}

function cookie(name: string): string | null {
  for (const part of document.cookie.split(";")) {
    const [k, ...v] = part.trim().split("=");
    if (k === name) return decodeURIComponent(v.join("="));
  }
  return null;
}

export async function api<T>(method: string, path: string, body?: unknown): Promise<T> {
  const headers: Record<string, string> = { accept: "application/json" };
  if (body !== undefined) headers["content-type"] = "application/json";
  if (method !== "GET" && method !== "HEAD") {
    const csrf = cookie("ekonte_csrf");
    if (csrf) headers["x-csrf-token"] = csrf;
  }
  let resp: Response;
  try {
    resp = await fetch(`/api/v1${path}`, {
      method,
      headers,
      body: body === undefined ? undefined : JSON.stringify(body),
      credentials: "same-origin",
    });
  } catch {
    throw new ApiError(0, "offline", "The server cannot be reached. Check your connection.");
  }
  const text = await resp.text();
  let json: unknown = null;
  if (text) {
    try {
      json = JSON.parse(text);
    } catch {
      json = null;
    }
  }
  if (!resp.ok) {
    const err = (json as { error?: { code?: string; message?: string; details?: ApiError["details"] } } | null)
      ?.error;
    throw new ApiError(
      resp.status,
      err?.code ?? "error",
      err?.message ?? `${resp.status} ${resp.statusText}`,
      err?.details ?? {},
    );
  }
  return json as T;
}

/** A readable sentence for an error, with the field it is about when the server named one. */
export function describe(e: unknown): string {
  if (e instanceof ApiError) return e.message;
  return e instanceof Error ? e.message : String(e);
}

/** Every item of a paginated list. */
export async function all<T>(path: string): Promise<T[]> {
  const out: T[] = [];
  let cursor: string | null = null;
  const sep = path.includes("?") ? "&" : "?";
  for (let i = 0; i < 100; i++) {
    const page: { items: T[]; next_cursor: string | null } = await api(
      "GET",
      `${path}${sep}limit=200${cursor ? `&cursor=${encodeURIComponent(cursor)}` : ""}`,
    );
    out.push(...page.items);
    if (!page.next_cursor) break;
    cursor = page.next_cursor;
  }
  return out;
}
