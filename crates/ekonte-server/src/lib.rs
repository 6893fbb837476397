//! HTTP for ekonte: REST under /api/v1, websocket push, auth, OpenAPI, the web client.
