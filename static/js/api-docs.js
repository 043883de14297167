// Starts Swagger UI on /docs. It lives in this file rather than in an inline script, as
// FastAPI's own docs page has it, because the site's policy runs scripts only from its own
// files. swagger-ui-bundle.js, loaded just before, defines SwaggerUIBundle.

const root = document.getElementById("swagger-ui");

window.ui = SwaggerUIBundle({
  url: root.dataset.openapiUrl,
  domNode: root,
  // FastAPI's defaults. The plain layout has no top bar to load other schemas and no badge
  // of validator.swagger.io (an image from another site, which the policy would block).
  layout: "BaseLayout",
  presets: [SwaggerUIBundle.presets.apis],
  deepLinking: true,
  showExtensions: true,
  showCommonExtensions: true,
});
