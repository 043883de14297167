// Logs the view of the page that welcomes a returning participant back.

import { logPageActivity } from "./api.js";

logPageActivity("welcome");
