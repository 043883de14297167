// A finished participant's return link: their code's Copy button and the dates in their
// time zone. No page view is logged: the link signs nobody in, so there is no one to log.

import { enableCopyCode } from "./copy-code.js";
import { showLocalDates } from "./local-dates.js";

showLocalDates();
enableCopyCode();
