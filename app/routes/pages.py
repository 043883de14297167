"""The participant's HTML pages: consent, instructions, the trials and completion."""

from fastapi import APIRouter

router = APIRouter()
